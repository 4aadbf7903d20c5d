//! The particle set, struct-of-arrays: one vector per quantity, indexed by particle.

pub use schemas::particle::Kind;

/// All particles. Boundary particles keep their (prescribed) velocity and move with it.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Particles {
    pub position: Vec<[f64; 2]>,
    pub velocity: Vec<[f64; 2]>,
    pub pressure: Vec<f64>,
    pub kind: Vec<Kind>,
    /// Stable identity (the index at creation).
    pub id: Vec<u32>,
    /// Boundary particles: unit normal of their wall, pointing into the fluid (zero if
    /// unknown, and for fluid particles). Used by the no-slip ghost velocity.
    pub normal: Vec<[f64; 2]>,
    /// Boundary particles: distance behind the wall surface (0 if unknown, and for fluid).
    pub depth: Vec<f64>,
}

impl Particles {
    pub fn len(&self) -> usize {
        self.position.len()
    }

    pub fn is_empty(&self) -> bool {
        self.position.is_empty()
    }

    /// Append one particle; its id is its index.
    pub fn push(&mut self, kind: Kind, position: [f64; 2], velocity: [f64; 2]) {
        self.push_boundary(kind, position, velocity, [0.0, 0.0], 0.0);
    }

    /// Append a particle with its wall normal (into the fluid) and depth behind the wall.
    pub fn push_boundary(&mut self, kind: Kind, position: [f64; 2], velocity: [f64; 2], normal: [f64; 2], depth: f64) {
        self.id.push(self.position.len() as u32);
        self.position.push(position);
        self.velocity.push(velocity);
        self.pressure.push(0.0);
        self.kind.push(kind);
        self.normal.push(normal);
        self.depth.push(depth);
    }

    /// Number of particles of one kind.
    pub fn count(&self, kind: Kind) -> usize {
        self.kind.iter().filter(|&&k| k == kind).count()
    }

    /// Indices of the fluid particles.
    pub fn fluid_indices(&self) -> Vec<usize> {
        (0..self.len()).filter(|&i| self.kind[i].is_fluid()).collect()
    }
}
