//! Time-step control: a fixed step checked against the Courant and viscous limits, or
//! sub-steps chosen under them from the actual particle speed.

use crate::solver::FluidError;

/// The explicit viscosity step is stable for `dt <= VISCOUS_NUMBER * rho * l0^2 / mu`
/// (the MPS Laplacian's largest eigenvalue is at most 8/lambda and lambda >= l0^2, so any
/// number up to 0.25 is stable; 0.2 keeps a margin).
pub const VISCOUS_NUMBER: f64 = 0.2;

/// The two limits on one step at the current state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// courant * l0 / u_max (infinite at rest).
    pub courant_dt: f64,
    /// VISCOUS_NUMBER * rho * l0^2 / mu (infinite when inviscid).
    pub viscous_dt: f64,
}

impl Limits {
    pub fn new(l0: f64, rho: f64, mu: f64, courant: f64, u_max: f64) -> Limits {
        Limits {
            courant_dt: if u_max > 0.0 {
                courant * l0 / u_max
            } else {
                f64::INFINITY
            },
            viscous_dt: if mu > 0.0 {
                VISCOUS_NUMBER * rho * l0 * l0 / mu
            } else {
                f64::INFINITY
            },
        }
    }

    pub fn max_dt(&self) -> f64 {
        self.courant_dt.min(self.viscous_dt)
    }
}

/// The fastest fluid particle: (speed, index); ties go to the lower index.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fastest {
    pub speed: f64,
    pub index: usize,
}

/// Refuse a fixed step `dt` over either limit (a clear error rather than a blow-up).
#[allow(clippy::too_many_arguments)]
pub fn check_fixed(
    step: u64,
    dt: f64,
    l0: f64,
    rho: f64,
    mu: f64,
    courant: f64,
    fastest: Fastest,
    id: u32,
) -> Result<(), FluidError> {
    let lim = Limits::new(l0, rho, mu, courant, fastest.speed);
    if dt > lim.courant_dt {
        return Err(FluidError::Courant {
            step,
            index: fastest.index,
            id,
            speed: fastest.speed,
            dt,
            number: dt * fastest.speed / l0,
            limit: courant,
            max_dt: lim.courant_dt,
        });
    }
    if dt > lim.viscous_dt {
        return Err(FluidError::Viscous {
            step,
            dt,
            max_dt: lim.viscous_dt,
        });
    }
    Ok(())
}

/// The next sub-step of an adaptive step with `remaining` time left: the remainder split
/// into the fewest equal parts that respect the limits.
pub fn adaptive_substep(remaining: f64, lim: &Limits) -> f64 {
    let max = lim.max_dt();
    if remaining <= max {
        return remaining;
    }
    let parts = (remaining / max * (1.0 + 1e-12)).ceil().max(1.0);
    remaining / parts
}
