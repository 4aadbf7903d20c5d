//! Particle kinds, with the code each has in snapshots (`wire::layout::PARTICLE_FIELDS`) and
//! in the logged point clouds.

/// What a particle is. The discriminants are its code in snapshots and logs (0..=4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[repr(u8)]
pub enum Kind {
    /// Moves with the flow.
    Fluid = 0,
    /// First boundary layer: pressure solved, velocity prescribed.
    Wall = 1,
    /// Behind the wall layer: counts in the number density only (no pressure), velocity prescribed.
    Dummy = 2,
    /// Part of a rigid body: computed as fluid for a step, then given the body's rigid motion
    /// (Koshizuka, Nobe & Oka 1998).
    Rigid = 3,
    /// The membrane's boundary layer: a wall that moves with the membrane (pressure solved).
    Membrane = 4,
}

impl Kind {
    /// Every kind, in code order.
    pub const ALL: [Kind; 5] = [Kind::Fluid, Kind::Wall, Kind::Dummy, Kind::Rigid, Kind::Membrane];

    /// The fluid proper (what its mass, area and energy count).
    pub fn is_fluid(self) -> bool {
        self == Kind::Fluid
    }

    /// Moves under the flow's forces in a step (viscosity, gravity, pressure, collisions):
    /// the fluid and the rigid bodies' particles.
    pub fn moves_with_flow(self) -> bool {
        matches!(self, Kind::Fluid | Kind::Rigid)
    }

    /// Carries a pressure unknown (takes part in the pressure equation and the gradient).
    pub fn solves_pressure(self) -> bool {
        self != Kind::Dummy
    }

    /// A boundary particle: its velocity is prescribed (zero for fixed walls), it moves with it.
    pub fn is_boundary(self) -> bool {
        !self.moves_with_flow()
    }

    /// The kind whose code is `v`.
    pub fn from_u8(v: u8) -> Option<Kind> {
        Kind::ALL.into_iter().find(|&k| k as u8 == v)
    }

    /// The code a snapshot's `kind` field carries.
    pub fn code(self) -> f64 {
        f64::from(self as u8)
    }

    /// The kind of a snapshot's `kind` value; `None` for a value that is no kind's code.
    pub fn from_code(code: f64) -> Option<Kind> {
        Kind::ALL.into_iter().find(|k| k.code() == code)
    }
}

#[cfg(test)]
mod tests {
    use super::Kind;

    #[test]
    fn codes_are_the_discriminants_and_come_back() {
        let codes: Vec<f64> = Kind::ALL.iter().map(|k| k.code()).collect();
        assert_eq!(codes, [0.0, 1.0, 2.0, 3.0, 4.0]);
        for k in Kind::ALL {
            assert_eq!(Kind::from_code(k.code()), Some(k));
            assert_eq!(Kind::from_u8(k as u8), Some(k));
        }
        assert_eq!(Kind::from_code(5.0), None);
        assert_eq!(Kind::from_code(0.5), None);
        assert_eq!(Kind::from_u8(5), None);
    }
}
