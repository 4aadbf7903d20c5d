//! Rigid valves: rods of particles hinged on the membrane (Koshizuka, Nobe & Oka 1998).
//!
//! A valve's particles are computed as fluid for a step (viscosity, pressure, collisions);
//! then the body keeps only what a hinge allows: the rotation about the hinge, which moves
//! with the membrane. Its angular velocity is the one that keeps the particles' angular
//! momentum about the hinge (equal masses): omega = sum r x (v - v_h) / sum |r|^2, its tip
//! moving at most a fifth of a spacing per sub-step, less a hinge spring's angular impulse
//! towards the closing stop (`spring`, default none). The angle is held within the stops and,
//! if the valve has a floor, so that the tip stays half a spacing above it; a stop absorbs
//! the rotation against it (an inelastic contact). The pivot is half a spacing below the
//! membrane, at the centre of the rod's top row: pivoting at the interface itself would swing
//! the rod's top corners up into the membrane's particles. The rod being moved kinematically,
//! fluid particles it runs into are then pushed out of its way ([`Valve::contact`], in [`contact`]): a
//! collision with the rigid body that keeps the angular momentum about the hinge.

mod contact;
mod valve;

pub use valve::{Valve, ValveState};
