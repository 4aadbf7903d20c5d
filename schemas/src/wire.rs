//! The protocol between the orchestrator and a node, as it sits in shared memory.
//!
//! Every message is a `[f64]` slice with a fixed-size `#[repr(C)]` user header, so that a node
//! in any language can read it without a serialiser. The orchestrator sends [`Command`]s, the
//! node answers each with one [`Reply`]. Lifecycle:
//!
//! ```text
//! node starts, opens its services      -> Reply::Hello   payload: x (node positions)
//!                                      -> Reply::State   payload: membrane state at step 0
//! Command::Advance {step, t, dt, iteration}  -> Reply::State   payload: state at step (after the step)
//!   (iteration 0 saves the state before the step; iteration k > 0 repeats the step from it)
//!   payload: the fluid loads (see layout)
//! Command::Finish                      -> Reply::Bye, then the process exits 0
//! any failure                          -> Reply::Error   header text: the message; exit non-zero
//! ```

use iceoryx2::prelude::ZeroCopySend;

/// Bytes of text a header carries (error messages, solver names). Longer text is cut.
pub const TEXT_CAPACITY: usize = 256;

/// Protocol revision; a node answering with another one is refused. 3: the fluid takes the
/// membrane's boundary and returns loads and its energy and area; 4: the membrane reports the
/// loads' work and the fluid its potential energy (the energy balance).
pub const PROTOCOL_VERSION: u32 = 4;

#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CommandKind {
    /// Take one step from `t` to `t + dt`, ending at step index `step`.
    Advance = 1,
    /// Stop: answer `Bye` and exit.
    Finish = 2,
    /// Write the node's whole state to the path in the payload (one UTF-8 byte per value),
    /// answer `Saved`.
    Save = 3,
    /// Read the state at the path in the payload (as `Save` wrote it) and carry on from it:
    /// answer the `State` of the loaded step, with a particle snapshot.
    Load = 4,
}

impl CommandKind {
    pub fn from_u32(v: u32) -> Option<Self> {
        match v {
            1 => Some(Self::Advance),
            2 => Some(Self::Finish),
            3 => Some(Self::Save),
            4 => Some(Self::Load),
            _ => None,
        }
    }
}

/// Header of every orchestrator -> node message.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("cosim::Command")]
pub struct Command {
    pub kind: u32,
    /// Coupling iteration within the step (0 for explicit coupling).
    pub iteration: u32,
    /// Bit set of `FLAG_*`: extra output asked for with this step.
    pub flags: u32,
    pub reserved: u32,
    /// Index of the step this command produces.
    pub step: u64,
    /// Time at the start of the step.
    pub t: f64,
    pub dt: f64,
}

impl Command {
    pub fn new(kind: CommandKind, step: u64, t: f64, dt: f64) -> Self {
        Self {
            kind: kind as u32,
            iteration: 0,
            flags: 0,
            reserved: 0,
            step,
            t,
            dt,
        }
    }

    pub fn with_flags(mut self, flags: u32) -> Self {
        self.flags = flags;
        self
    }

    /// Iteration k of the step: 0 starts it, k > 0 repeats it from the same start.
    pub fn with_iteration(mut self, iteration: u32) -> Self {
        self.iteration = iteration;
        self
    }
}

/// `Command::flags`: append the particle snapshot to the fluid's `State` reply.
pub const FLAG_SNAPSHOT: u32 = 1;

#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReplyKind {
    /// The node is up: header text is the solver's name, `value` the protocol version.
    Hello = 1,
    /// A state after step `step` (payload laid out per role, see [`layout`]).
    State = 2,
    /// Finished cleanly.
    Bye = 3,
    /// Failed: header text says why. The node exits non-zero after sending it.
    Error = 4,
    /// The state of step `step` was written to the path of the `Save` command.
    Saved = 5,
}

impl ReplyKind {
    pub fn from_u32(v: u32) -> Option<Self> {
        match v {
            1 => Some(Self::Hello),
            2 => Some(Self::State),
            3 => Some(Self::Bye),
            4 => Some(Self::Error),
            5 => Some(Self::Saved),
            _ => None,
        }
    }
}

/// Header of every node -> orchestrator message.
#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("cosim::Reply")]
pub struct Reply {
    pub kind: u32,
    /// Hello: protocol version. Otherwise 0.
    pub value: u32,
    pub step: u64,
    pub t: f64,
    pub text_len: u32,
    pub text: [u8; TEXT_CAPACITY],
}

impl Default for Reply {
    fn default() -> Self {
        Self {
            kind: 0,
            value: 0,
            step: 0,
            t: 0.0,
            text_len: 0,
            text: [0; TEXT_CAPACITY],
        }
    }
}

impl Reply {
    pub fn new(kind: ReplyKind, step: u64, t: f64, text: &str) -> Self {
        let mut r = Self {
            kind: kind as u32,
            value: 0,
            step,
            t,
            text_len: 0,
            text: [0; TEXT_CAPACITY],
        };
        r.set_text(text);
        r
    }

    /// Store `text`, cut at a character boundary if it does not fit.
    pub fn set_text(&mut self, text: &str) {
        let mut end = text.len().min(TEXT_CAPACITY);
        while !text.is_char_boundary(end) {
            end -= 1;
        }
        self.text[..end].copy_from_slice(&text.as_bytes()[..end]);
        self.text_len = end as u32;
    }

    pub fn text(&self) -> String {
        let n = (self.text_len as usize).min(TEXT_CAPACITY);
        String::from_utf8_lossy(&self.text[..n]).into_owned()
    }
}

/// Generates a `#[repr(C)]` struct of named `f64` scalars that travel on the wire in
/// declaration order, with their names (`NAMES`, the field names in logs), their count (`LEN`),
/// and `write_to` / `read_from` in that order.
macro_rules! wire_scalars {
    ($(#[$meta:meta])* pub struct $name:ident { $($(#[$field_meta:meta])* $field:ident,)* }) => {
        $(#[$meta])*
        #[repr(C)]
        #[derive(Debug, Clone, Copy, PartialEq, Default)]
        pub struct $name {
            $($(#[$field_meta])* pub $field: f64,)*
        }

        impl $name {
            /// The field names, in wire order.
            pub const NAMES: &'static [&'static str] = &[$(stringify!($field)),*];
            /// Values on the wire.
            pub const LEN: usize = Self::NAMES.len();

            /// (name, value) of every field, in wire order.
            pub fn named(&self) -> [(&'static str, f64); Self::LEN] {
                [$((stringify!($field), self.$field)),*]
            }

            /// Write the fields, in declaration order, to `out[..LEN]`. Panics if `out` is shorter.
            pub fn write_to(&self, out: &mut [f64]) {
                out[..Self::LEN].copy_from_slice(&[$(self.$field),*]);
            }

            /// Read the fields, in declaration order, from `values[..LEN]`. Panics if `values`
            /// is shorter.
            pub fn read_from(values: &[f64]) -> Self {
                let &[$($field),*] = &values[..Self::LEN] else {
                    unreachable!("a slice of LEN values")
                };
                Self { $($field),* }
            }
        }
    };
}

/// Payload layouts: which arrays, in which order. N is the number of membrane nodes.
pub mod layout {
    /// Membrane `Advance` payload: fluid loads at the nodes, `[f_p (N), f_v (N)]`.
    pub fn membrane_in_len(n: usize) -> usize {
        2 * n
    }

    wire_scalars! {
        /// Scalars at the end of a membrane `State` payload.
        pub struct MembraneScalars {
            /// The enclosed volume.
            volume,
            /// The volume multiplier lambda of the step.
            lambda,
            /// Minimiser iterations of the step (1 for the direct solvers).
            iterations,
            /// The minimiser's final residual.
            residual,
            /// The solver's discrete energy.
            energy,
            /// The node's own compute of the step, seconds.
            solve_seconds,
            /// The work `membrane.force` did on the membrane over the step, and the work of the
            /// fluid's loads, in the solver's energy balance: energy after = energy before +
            /// both works - what the scheme dissipates.
            work_external,
            work_fluid,
        }
    }

    /// Membrane `State` payload: `[eta (N), eta_t (N), MembraneScalars]`.
    pub fn membrane_out_len(n: usize) -> usize {
        2 * n + MembraneScalars::LEN
    }

    /// A membrane `State`, borrowed from a payload.
    #[derive(Debug, Clone, Copy)]
    pub struct MembraneStateView<'a> {
        pub eta: &'a [f64],
        pub eta_t: &'a [f64],
        pub scalars: MembraneScalars,
    }

    impl<'a> MembraneStateView<'a> {
        /// Split a payload of `membrane_out_len(n)` values; `None` if the length is wrong.
        pub fn parse(payload: &'a [f64], n: usize) -> Option<Self> {
            if payload.len() != membrane_out_len(n) {
                return None;
            }
            let (eta, rest) = payload.split_at(n);
            let (eta_t, scalars) = rest.split_at(n);
            Some(Self {
                eta,
                eta_t,
                scalars: MembraneScalars::read_from(scalars),
            })
        }

        /// The first value that is not finite (eta, eta_t, then the scalars), if any: a node in
        /// any language can send NaN, and nothing non-finite may be logged or coupled.
        pub fn non_finite(&self) -> Option<NonFinite> {
            first_non_finite([("eta", self.eta), ("eta_t", self.eta_t)], self.scalars.named())
        }
    }

    /// The first value of a state that is not finite: which quantity, at which entry (a
    /// membrane node, a particle, a valve; `None` for a scalar), and the value itself.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct NonFinite {
        pub quantity: &'static str,
        pub index: Option<usize>,
        pub value: f64,
    }

    /// The first non-finite entry among named arrays, then named scalars.
    fn first_non_finite<'v>(
        arrays: impl IntoIterator<Item = (&'static str, &'v [f64])>,
        scalars: impl IntoIterator<Item = (&'static str, f64)>,
    ) -> Option<NonFinite> {
        let in_arrays = arrays.into_iter().find_map(|(quantity, values)| {
            let index = values.iter().position(|v| !v.is_finite())?;
            Some(NonFinite {
                quantity,
                index: Some(index),
                value: values[index],
            })
        });
        in_arrays.or_else(|| {
            scalars.into_iter().find(|(_, v)| !v.is_finite()).map(|(quantity, value)| NonFinite {
                quantity,
                index: None,
                value,
            })
        })
    }

    wire_scalars! {
        /// Fluid `Hello` payload.
        pub struct FluidHello {
            /// Particles K (fluid and boundary): the snapshot's length.
            particles,
            fluid_particles,
            /// Particle spacing l0.
            spacing,
            /// Mass of one fluid particle per unit depth.
            particle_mass,
        }
    }

    /// Fluid `Advance` payload: the membrane's boundary at the end of the step,
    /// `[eta (N), eta_t (N)]` (empty for a fluid alone).
    pub fn fluid_in_len(n: usize) -> usize {
        2 * n
    }

    wire_scalars! {
        /// Scalars of a fluid `State`, after the loads. Stage times are seconds.
        pub struct FluidScalars {
            /// Time at the end of the step.
            time,
            substeps,
            /// Pressure-solve iterations (summed over sub-steps), and the most in one sub-step.
            ppe_iterations,
            ppe_max_iterations,
            ppe_residual,
            unknowns,
            free_surface,
            collisions,
            min_distance,
            max_speed,
            courant,
            seconds_neighbours,
            seconds_explicit,
            seconds_collision,
            seconds_assemble,
            seconds_solve,
            seconds_correct,
            /// The node's whole step.
            seconds_step,
            fluid_particles,
            fluid_mass,
            /// The fluid particles' sum m v^2 / 2 (per unit depth).
            kinetic_energy,
            /// The area the fluid particles fill, sum l0^2 n0 / n_i (it shrinks when the fluid
            /// is compressed).
            fluid_area,
            /// The fluid area that crossed `fluid.flux_section` towards +x in the step (net).
            flux,
            /// The fluid particles' mean x-velocity.
            mean_vx,
            /// The fluid particles' sum -m g.x (per unit depth; from y = 0, x = 0).
            potential_energy,
        }
    }

    /// Quantities per particle in a snapshot, each an array of K values, in this order
    /// (`kind`: [`crate::particle::Kind::code`]).
    pub const PARTICLE_FIELDS: [&str; 7] = ["x", "y", "vx", "vy", "p", "kind", "id"];

    /// Fluid `State` payload: `[f_p (N), f_v (N), FluidScalars, valve angles (V),
    /// (snapshot: K x PARTICLE_FIELDS)]`, N membrane nodes coupled (0 for a fluid alone), V
    /// valves, the snapshot only when asked for with `FLAG_SNAPSHOT`.
    pub fn fluid_out_len(n: usize, valves: usize, particles: Option<usize>) -> usize {
        2 * n + FluidScalars::LEN + valves + particles.map_or(0, |k| k * PARTICLE_FIELDS.len())
    }

    /// A fluid `State`, borrowed from a payload.
    #[derive(Debug, Clone, Copy)]
    pub struct FluidStateView<'a> {
        pub f_p: &'a [f64],
        pub f_v: &'a [f64],
        pub scalars: FluidScalars,
        /// Each valve's angle, radians from hanging down.
        pub valves: &'a [f64],
        /// The arrays of `PARTICLE_FIELDS`, each K long, if a snapshot came along.
        pub snapshot: Option<&'a [f64]>,
    }

    impl<'a> FluidStateView<'a> {
        /// Split a payload for N membrane nodes, V valves and K particles; `None` if the length
        /// fits neither with nor without a snapshot.
        pub fn parse(payload: &'a [f64], n: usize, v: usize, k: usize) -> Option<Self> {
            let snapshot = if payload.len() == fluid_out_len(n, v, Some(k)) {
                true
            } else if payload.len() == fluid_out_len(n, v, None) {
                false
            } else {
                return None;
            };
            let (f_p, rest) = payload.split_at(n);
            let (f_v, rest) = rest.split_at(n);
            let (scalars, rest) = rest.split_at(FluidScalars::LEN);
            let (valves, rest) = rest.split_at(v);
            Some(Self {
                f_p,
                f_v,
                scalars: FluidScalars::read_from(scalars),
                valves,
                snapshot: snapshot.then_some(rest),
            })
        }

        /// The first value that is not finite (f_p, f_v, the valve angles, the snapshot's
        /// particle fields, then the scalars), if any.
        pub fn non_finite(&self) -> Option<NonFinite> {
            let fields = PARTICLE_FIELDS.iter().filter_map(|&name| Some((name, self.field(name)?)));
            let arrays = [("f_p", self.f_p), ("f_v", self.f_v), ("valve angle", self.valves)];
            first_non_finite(arrays.into_iter().chain(fields), self.scalars.named())
        }

        /// One particle field of the snapshot by its name in `PARTICLE_FIELDS`.
        pub fn field(&self, name: &str) -> Option<&'a [f64]> {
            let snap = self.snapshot?;
            let k = snap.len() / PARTICLE_FIELDS.len();
            let i = PARTICLE_FIELDS.iter().position(|n| *n == name)?;
            Some(&snap[i * k..(i + 1) * k])
        }
    }

    #[cfg(test)]
    mod tests {
        use super::*;

        /// The order external solvers and logs rely on.
        #[test]
        fn scalars_keep_their_wire_order() {
            assert_eq!(
                MembraneScalars::NAMES.join(" "),
                "volume lambda iterations residual energy solve_seconds work_external work_fluid"
            );
            assert_eq!(FluidHello::NAMES.join(" "), "particles fluid_particles spacing particle_mass");
            assert_eq!(
                FluidScalars::NAMES.join(" "),
                "time substeps ppe_iterations ppe_max_iterations ppe_residual unknowns free_surface collisions \
                 min_distance max_speed courant seconds_neighbours seconds_explicit seconds_collision seconds_assemble \
                 seconds_solve seconds_correct seconds_step fluid_particles fluid_mass kinetic_energy fluid_area flux \
                 mean_vx potential_energy"
            );
            assert_eq!(FluidScalars::LEN, 25);
            assert_eq!(std::mem::size_of::<FluidScalars>(), 25 * 8);
        }

        #[test]
        fn the_first_non_finite_value_is_named_with_its_entry() {
            let n = 3;
            let mut m = vec![1.0; membrane_out_len(n)];
            assert_eq!(MembraneStateView::parse(&m, n).unwrap().non_finite(), None);
            m[2 * n + 4] = f64::INFINITY;
            let bad = MembraneStateView::parse(&m, n).unwrap().non_finite().unwrap();
            assert_eq!((bad.quantity, bad.index, bad.value), ("energy", None, f64::INFINITY));
            m[n + 1] = f64::NAN;
            let bad = MembraneStateView::parse(&m, n).unwrap().non_finite().unwrap();
            assert_eq!((bad.quantity, bad.index), ("eta_t", Some(1)));

            let (v, k) = (1, 2);
            let mut f = vec![0.5; fluid_out_len(n, v, Some(k))];
            assert_eq!(FluidStateView::parse(&f, n, v, k).unwrap().non_finite(), None);
            f[fluid_out_len(n, v, None) + 3 * k + 1] = f64::NEG_INFINITY;
            let bad = FluidStateView::parse(&f, n, v, k).unwrap().non_finite().unwrap();
            assert_eq!((bad.quantity, bad.index), ("vy", Some(1)));
            f[2 * n + FluidScalars::LEN] = f64::NAN;
            let bad = FluidStateView::parse(&f, n, v, k).unwrap().non_finite().unwrap();
            assert_eq!((bad.quantity, bad.index), ("valve angle", Some(0)));
            f[2 * n + 20] = f64::NAN;
            f.truncate(fluid_out_len(n, v, None));
            f[2 * n + FluidScalars::LEN] = 0.0;
            let bad = FluidStateView::parse(&f, n, v, k).unwrap().non_finite().unwrap();
            assert_eq!((bad.quantity, bad.index), ("kinetic_energy", None));
        }

        #[test]
        fn scalars_go_out_and_come_back_in_declaration_order() {
            let values: Vec<f64> = (0..FluidScalars::LEN).map(|i| i as f64).collect();
            let s = FluidScalars::read_from(&values);
            assert_eq!((s.time, s.ppe_residual, s.kinetic_energy, s.mean_vx), (0.0, 4.0, 20.0, 23.0));
            let mut out = vec![-1.0; FluidScalars::LEN + 1];
            s.write_to(&mut out);
            assert_eq!(&out[..FluidScalars::LEN], &values[..]);
            assert_eq!(out[FluidScalars::LEN], -1.0);
            let m = MembraneScalars::read_from(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0]);
            assert_eq!((m.volume, m.energy, m.solve_seconds, m.work_fluid), (1.0, 5.0, 6.0, 8.0));
        }
    }
}
