//! Chebyshev semi-iterative acceleration of a step's Jacobi
//! velocity-modification passes (`simulation.velocity_modification =
//! "jacobi_chebyshev"`; Wang 2015, "A Chebyshev semi-iterative approach for
//! accelerating projective and position-based dynamics"): after
//! [`CHEBYSHEV_DELAY`] plain passes, pass k + 1's result q̂ becomes
//! ω (q̂ − q⁽ᵏ⁻¹⁾) + q⁽ᵏ⁻¹⁾, q⁽ᵏ⁻¹⁾ the state at the start of the pass before,
//! with ω from the spectral-radius estimate [`CHEBYSHEV_RHO`]. A pass moves
//! x by its change in v times the lag, so x and v are extrapolated alike.
//!
//! Chosen by measurement (2026-12-25, docs/results/dev-machine/velocity-modification-jacobi.md):
//! plain Jacobi never holds moving-body (a cloth in tension from its pins
//! to the sphere) at τ + 1 %; with ρ = 0.97 after 4 plain passes, 24 passes
//! hold every scene tried. ρ = 0.99 diverges, and starting at once makes
//! strain spike early in a run.

use glam::DVec3;

/// The estimate of the Jacobi iteration's spectral radius ρ.
pub const CHEBYSHEV_RHO: f64 = 0.97;
/// Plain Jacobi passes at the start of every step (at least 1: the first
/// extrapolation needs the state two passes back).
pub const CHEBYSHEV_DELAY: u32 = 4;

/// The states a step's passes extrapolate from: scratch owned by the
/// technique, never part of the state.
#[derive(Debug, Default)]
pub struct Chebyshev {
    omega: f64,
    start: (Vec<DVec3>, Vec<DVec3>),
    before: (Vec<DVec3>, Vec<DVec3>),
}

impl Chebyshev {
    /// Keeps x (m) and v (m/s) as a pass starts.
    pub fn pass_starts(&mut self, x: &[DVec3], v: &[DVec3]) {
        std::mem::swap(&mut self.start, &mut self.before);
        self.start.0.clear();
        self.start.0.extend_from_slice(x);
        self.start.1.clear();
        self.start.1.extend_from_slice(v);
    }

    /// Extrapolates pass `pass`'s result (x, v) (pass 0 is a step's first)
    /// from the state at the start of the pass before.
    pub fn pass_ended(&mut self, pass: u32, x: &mut [DVec3], v: &mut [DVec3]) {
        let rho2 = CHEBYSHEV_RHO * CHEBYSHEV_RHO;
        if pass < CHEBYSHEV_DELAY {
            self.omega = 1.0;
            return;
        }
        self.omega = if pass == CHEBYSHEV_DELAY { 2.0 / (2.0 - rho2) } else { 4.0 / (4.0 - rho2 * self.omega) };
        let (bx, bv) = &self.before;
        for i in 0..x.len() {
            x[i] = (x[i] - bx[i]) * self.omega + bx[i];
            v[i] = (v[i] - bv[i]) * self.omega + bv[i];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The weights fall from 2 / (2 − ρ²) towards 2 / (1 + √(1 − ρ²)), and a
    /// pass extrapolates from the state two pass-starts back: on a scalar
    /// iteration that contracts by ρ a pass, 12 accelerated passes land far
    /// nearer its fixed point 0 than 12 plain ones.
    #[test]
    fn the_extrapolation_weights_and_states_are_wang_s() {
        let mut c = Chebyshev::default();
        let (mut x, mut v) = (vec![DVec3::ONE], vec![DVec3::ONE]);
        let mut plain = 1.0f64;
        let mut omegas = Vec::new();
        for pass in 0..12u32 {
            c.pass_starts(&x, &v);
            x[0] *= CHEBYSHEV_RHO;
            v[0] *= CHEBYSHEV_RHO;
            plain *= CHEBYSHEV_RHO;
            c.pass_ended(pass, &mut x, &mut v);
            omegas.push(c.omega);
        }
        assert!(omegas[..CHEBYSHEV_DELAY as usize].iter().all(|w| *w == 1.0), "{omegas:?}");
        let rho2 = CHEBYSHEV_RHO * CHEBYSHEV_RHO;
        assert!((omegas[CHEBYSHEV_DELAY as usize] - 2.0 / (2.0 - rho2)).abs() < 1e-12);
        let limit = 2.0 / (1.0 + (1.0 - rho2).sqrt());
        assert!(omegas.windows(2).skip(CHEBYSHEV_DELAY as usize).all(|w| w[1] < w[0] && w[1] > limit), "{omegas:?}");
        assert_eq!(x[0], v[0]);
        assert!(x[0].x.abs() < 0.5 * plain, "accelerated {} against plain {plain}", x[0].x);
    }
}
