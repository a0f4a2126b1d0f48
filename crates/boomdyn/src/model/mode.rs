//! Ritz (assumed) mode shapes of a boom in its floating frame, by family.
//!
//! The deflection of boom k along its normal n_k is v_k(x, t) = sum_p q_kp phi_p(x) (seed
//! eq. 8). Every family keeps the boom's base on its joint (phi_p(0) = 0); they differ in how the
//! floating frame is attached, which decides what theta_k means:
//!
//! - `pinned-pinned-sine` (the seed's): phi_p = sin(p pi x / l), zero at both ends. The frame is
//!   the chord from joint to tip; the tips do not deflect in it.
//! - `clamped-free`: the cantilever's beam functions
//!   phi_p = [cosh bx - cos bx - s_p (sinh bx - sin bx)] / 2 with b = beta_p, cos(beta l)
//!   cosh(beta l) = -1 and s_p = (cosh bl + cos bl) / (sinh bl + sin bl); zero deflection and
//!   slope at the base. The frame is tangent to the boom at its base; the tip deflects (phi_p(l)
//!   = +-1).
//! - `free-free`: the free beam's functions
//!   f_p = cosh bx + cos bx - s_p (sinh bx + sin bx), cos(beta l) cosh(beta l) = 1 (the elastic
//!   roots), s_p = (cosh bl - cos bl) / (sinh bl - sin bl), used as phi_p = (f_p(x) - f_p(0)) / 2
//!   so that the base stays on the joint. The frame's origin is the joint and its axis the
//!   direction from which the free-free shapes are measured; base slope and tip deflection are
//!   free.
//!
//! Each f_p is an exact eigenfunction of the uniform beam with its boundary conditions:
//! EI f'''' = rho omega^2 f with omega_p = beta_p^2 sqrt(EI / rho). The hyperbolic parts are
//! evaluated as exponentials of beta (x - l) and -beta x, so that no cosh - sinh difference of
//! two huge numbers is formed (mode 64 has beta l ~ 200).

use serde::{Deserialize, Serialize};
use std::f64::consts::PI;
use std::sync::OnceLock;

/// How many frequency parameters per family are computed once and kept: every mode a model can
/// have ([`crate::model::MAX_MODES`]).
pub(crate) const ROOT_TABLE_LEN: usize = 64;

/// A family of mode shapes on a boom of length `l` (m).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum ModeFamily {
    /// phi_p(x) = sin(p pi x / l): the seed's modes, zero deflection at both ends (eq. 8); the
    /// frame is the chord.
    #[default]
    PinnedPinnedSine,
    /// Cantilever beam functions: zero deflection and slope at the base; the frame is the base
    /// tangent and the tip deflects.
    ClampedFree,
    /// Free-free beam functions less their value at the base: the base stays on the joint,
    /// slope at the base and tip deflection are free.
    FreeFree,
}

/// Value and first two derivatives of one mode shape at one abscissa.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModeValue {
    /// phi_p(x), dimensionless.
    pub value: f64,
    /// dphi_p/dx (1/m).
    pub slope: f64,
    /// d2phi_p/dx2 (1/m^2), the curvature that enters the strain energy.
    pub curvature: f64,
}

impl ModeFamily {
    /// Every family, in the order of the documentation.
    pub const ALL: [ModeFamily; 3] = [
        ModeFamily::PinnedPinnedSine,
        ModeFamily::ClampedFree,
        ModeFamily::FreeFree,
    ];

    /// Mode `p` (1-based, as in the paper) at abscissa `x` (m) of a boom of length `length` (m),
    /// as used in the chain (zero at the base).
    pub fn evaluate(self, p: usize, x: f64, length: f64) -> ModeValue {
        match self {
            ModeFamily::PinnedPinnedSine => {
                let k = p as f64 * PI / length;
                let (s, c) = (k * x).sin_cos();
                ModeValue {
                    value: s,
                    slope: k * c,
                    curvature: -k * k * s,
                }
            }
            ModeFamily::ClampedFree => {
                let f = self.beam_function(p, x, length);
                ModeValue {
                    value: 0.5 * f.value,
                    slope: 0.5 * f.slope,
                    curvature: 0.5 * f.curvature,
                }
            }
            ModeFamily::FreeFree => {
                let f = self.beam_function(p, x, length);
                let base = self.beam_function(p, 0.0, length).value;
                ModeValue {
                    value: 0.5 * (f.value - base),
                    slope: 0.5 * f.slope,
                    curvature: 0.5 * f.curvature,
                }
            }
        }
    }

    /// The dimensionless frequency parameter beta_p l of mode `p` (1-based): the p-th positive
    /// root of the family's characteristic equation (sin(beta l) = 0, cos cosh = -1, cos cosh = 1
    /// without the rigid-body root 0). The boom alone, with these supports, has
    /// omega_p = (beta_p l)^2 / l^2 sqrt(EI / rho).
    ///
    /// The Newton roots of the first 64 modes (every mode a model can have) of each family are computed once
    /// per process and then read from a table (the same bits: the iteration is deterministic);
    /// higher modes are solved for on each call.
    pub fn frequency_parameter(self, p: usize) -> f64 {
        static CLAMPED_FREE: OnceLock<[f64; ROOT_TABLE_LEN]> = OnceLock::new();
        static FREE_FREE: OnceLock<[f64; ROOT_TABLE_LEN]> = OnceLock::new();
        let table = match self {
            ModeFamily::PinnedPinnedSine => return p as f64 * PI,
            ModeFamily::ClampedFree => &CLAMPED_FREE,
            ModeFamily::FreeFree => &FREE_FREE,
        };
        match p.checked_sub(1).filter(|&i| i < ROOT_TABLE_LEN) {
            Some(i) => table.get_or_init(|| std::array::from_fn(|i| self.solve_root(i + 1)))[i],
            None => self.solve_root(p),
        }
    }

    /// The p-th root of the characteristic equation by Newton's method (not the sine family's,
    /// which is p pi).
    fn solve_root(self, p: usize) -> f64 {
        let p = p as f64;
        match self {
            ModeFamily::PinnedPinnedSine => p * PI,
            // cos x cosh x = -1  <=>  cos x + 1/cosh x = 0, well conditioned for large x.
            ModeFamily::ClampedFree => newton_root((p - 0.5) * PI, 1.0),
            // cos x cosh x = 1  <=>  cos x - 1/cosh x = 0.
            ModeFamily::FreeFree => newton_root((p + 0.5) * PI, -1.0),
        }
    }

    /// The beam function f_p itself (clamped-free and free-free; the sine otherwise), unscaled
    /// and unshifted: the exact eigenfunction of the uniform beam with the family's supports.
    pub(crate) fn beam_function(self, p: usize, x: f64, length: f64) -> ModeValue {
        let bl = self.frequency_parameter(p);
        let b = bl / length;
        let (sin_bl, cos_bl) = bl.sin_cos();
        let (sx, cx) = (b * x).sin_cos();
        // e^{-bl}, and e^{b(x-l)}, e^{-bx}, both <= 1 on [0, l].
        let em = (-bl).exp();
        let (up, down) = ((b * (x - length)).exp(), (-b * x).exp());
        // The hyperbolic part h(x) = cosh bx - s sinh bx = (1+s)/2 e^{-bx} + (1-s)/2 e^{bx},
        // with (1 - s) e^{bx} = 2 (1 - s) sinh-free form e^{b(x-l)} N / D', where for
        //   clamped-free: 1 - s = (sin bl - cos bl - e^{-bl}) / (sinh bl + sin bl),
        //   free-free:    1 - s = (cos bl - sin bl - e^{-bl}) / (sinh bl - sin bl),
        // and e^{bx} / sinh(bl) +- sin bl = 2 e^{b(x-l)} / (1 - e^{-2bl} +- 2 sin bl e^{-bl}).
        let (numerator, sign) = match self {
            ModeFamily::PinnedPinnedSine => {
                return ModeFamily::PinnedPinnedSine.evaluate(p, x, length)
            }
            ModeFamily::ClampedFree => (sin_bl - cos_bl - em, 1.0),
            ModeFamily::FreeFree => (cos_bl - sin_bl - em, -1.0),
        };
        let denominator = 1.0 - em * em + sign * 2.0 * sin_bl * em;
        let one_minus_s_grow = numerator * up / denominator; // (1 - s)/2 e^{bx}
                                                             // s itself: s = 1 - (1 - s), with (1 - s) = numerator * 2 e^{-bl} / denominator.
        let one_minus_s = 2.0 * numerator * em / denominator;
        let one_plus_s_decay = 0.5 * (2.0 - one_minus_s) * down; // (1 + s)/2 e^{-bx}
        let s = 1.0 - one_minus_s;
        let h = one_plus_s_decay + one_minus_s_grow;
        let dh = b * (one_minus_s_grow - one_plus_s_decay);
        // Trigonometric part: clamped-free -cos bx + s sin bx, free-free cos bx - s sin bx.
        let t = -sign * (cx - s * sx);
        let dt = -sign * b * (-sx - s * cx);
        let ddt = -sign * b * b * (-cx + s * sx);
        ModeValue {
            value: h + t,
            slope: dh + dt,
            curvature: b * b * h + ddt,
        }
    }

    /// Short name used in scenario files.
    pub fn name(self) -> &'static str {
        match self {
            ModeFamily::PinnedPinnedSine => "pinned-pinned-sine",
            ModeFamily::ClampedFree => "clamped-free",
            ModeFamily::FreeFree => "free-free",
        }
    }

    /// Whether the shapes vanish at the tip (x = l): then a force at the tip loads the floating
    /// frame, not the modes.
    pub(crate) fn pins_the_tip(self) -> bool {
        matches!(self, ModeFamily::PinnedPinnedSine)
    }
}

/// The root near `guess` of cos x + sign / cosh x = 0 by Newton's method (sign = 1: clamped-free,
/// -1: free-free). The roots are within 0.4 of the guesses (p -+ 1/2) pi, and the function is
/// monotone there, so the iteration converges to the root of that index.
fn newton_root(guess: f64, sign: f64) -> f64 {
    let mut x = guess;
    for _ in 0..60 {
        let sech = 1.0 / x.cosh();
        let f = x.cos() + sign * sech;
        let df = -x.sin() - sign * sech * x.tanh();
        let dx = f / df;
        x -= dx;
        if dx.abs() <= 1e-15 * x {
            break;
        }
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mode_derivatives_match_finite_differences() {
        let (l, h) = (7.5, 1e-4);
        for family in ModeFamily::ALL {
            for p in 1..=6 {
                let f = |x| family.evaluate(p, x, l);
                for x in [0.3, 2.3, 7.1] {
                    let m = f(x);
                    let slope_fd = (f(x + h).value - f(x - h).value) / (2.0 * h);
                    let curv_fd = (f(x + h).slope - f(x - h).slope) / (2.0 * h);
                    // Central differences: error ~ h^2 |phi'''| / 6 with |phi'''| <= 2 b^3 and
                    // b = beta_6 / l <= 2.7 1/m -> < 1.5e-7 (beam functions are bounded by 2).
                    let tol = 2e-7;
                    assert!(
                        (m.slope - slope_fd).abs() < tol,
                        "{family:?} p = {p} x = {x}"
                    );
                    assert!(
                        (m.curvature - curv_fd).abs() < tol,
                        "{family:?} p = {p} x = {x}"
                    );
                }
            }
        }
    }

    #[test]
    fn sine_modes_vanish_at_both_pins() {
        for p in 1..=8 {
            let f = |x| ModeFamily::PinnedPinnedSine.evaluate(p, x, 8.5).value;
            assert!(f(0.0).abs() < 1e-15);
            assert!(f(8.5).abs() < 1e-14);
        }
    }

    #[test]
    fn frequency_parameters_are_the_tabulated_roots() {
        // Blevins, Formulas for natural frequency and mode shape, table 8-1 (lambda_i).
        let clamped = [
            1.875104069,
            4.694091133,
            7.854757438,
            10.99554073,
            14.13716839,
        ];
        let free = [
            4.730040745,
            7.853204624,
            10.99560784,
            14.13716549,
            17.27875966,
        ];
        for p in 1..=5 {
            let c = ModeFamily::ClampedFree.frequency_parameter(p);
            let f = ModeFamily::FreeFree.frequency_parameter(p);
            assert!((c - clamped[p - 1]).abs() < 1e-8, "clamped-free {p}: {c}");
            assert!((f - free[p - 1]).abs() < 1e-8, "free-free {p}: {f}");
        }
        for p in 1..=64 {
            let c = ModeFamily::ClampedFree.frequency_parameter(p);
            let f = ModeFamily::FreeFree.frequency_parameter(p);
            // The characteristic equations themselves (scaled by 1/cosh to stay finite), to the
            // rounding of the argument: cos moves by up to x eps within one ulp of x.
            let tol = |x: f64| 4.0 * x * f64::EPSILON;
            assert!(
                (c.cos() + 1.0 / c.cosh()).abs() < tol(c),
                "clamped-free {p}"
            );
            assert!((f.cos() - 1.0 / f.cosh()).abs() < tol(f), "free-free {p}");
        }
    }

    #[test]
    fn kept_roots_are_the_bits_newton_gives() {
        for family in [ModeFamily::ClampedFree, ModeFamily::FreeFree] {
            for p in 1..=ROOT_TABLE_LEN + 2 {
                assert_eq!(
                    family.frequency_parameter(p).to_bits(),
                    family.solve_root(p).to_bits(),
                    "{family:?} {p}"
                );
            }
        }
        assert_eq!(ROOT_TABLE_LEN, crate::model::MAX_MODES);
    }

    #[test]
    fn beam_functions_meet_their_boundary_conditions() {
        let l = 6.0;
        let third = |family: ModeFamily, p, x: f64| {
            let h = 1e-5;
            (family.beam_function(p, x + h, l).curvature
                - family.beam_function(p, x - h, l).curvature)
                / (2.0 * h)
        };
        for p in [1, 2, 5, 20, 64] {
            let b = ModeFamily::ClampedFree.frequency_parameter(p) / l;
            let c0 = ModeFamily::ClampedFree.beam_function(p, 0.0, l);
            let cl = ModeFamily::ClampedFree.beam_function(p, l, l);
            // Deflection and slope zero at the clamp, moment and shear zero at the free end,
            // relative to the size of each derivative (2, 2b, 2b^2, 2b^3).
            assert!(
                c0.value.abs() < 1e-12 && c0.slope.abs() < 1e-12 * b,
                "p = {p}"
            );
            assert!(
                cl.curvature.abs() < 1e-11 * b * b,
                "p = {p}: {}",
                cl.curvature
            );
            assert!((cl.value.abs() - 2.0).abs() < 1e-10, "tip value 2, p = {p}");
            let f0 = ModeFamily::FreeFree.beam_function(p, 0.0, l);
            let fl = ModeFamily::FreeFree.beam_function(p, l, l);
            assert!(f0.curvature.abs() < 1e-11 * b * b && fl.curvature.abs() < 1e-11 * b * b);
            if p <= 5 {
                // Shear by a central difference of the curvature centred h = 1e-5 inside the end:
                // f''' there is f'''(end) + O(h f'''') with |f''''| = b^4 |f| <= 2 b^4, and the
                // difference itself errs by h^2 |f^(5)| / 6 and 1e-16 |f''| / h: below 4 h b^4.
                let h = 1e-5;
                for (family, x) in [
                    (ModeFamily::ClampedFree, l - h),
                    (ModeFamily::FreeFree, h),
                    (ModeFamily::FreeFree, l - h),
                ] {
                    let b = family.frequency_parameter(p) / l;
                    let tol = 4.0 * h * b.powi(4);
                    assert!(
                        third(family, p, x).abs() < tol,
                        "{family:?} p = {p} x = {x}"
                    );
                }
            }
        }
    }

    /// The beam functions of both free families are the uniform beam's eigenfunctions: their
    /// Rayleigh quotients int f''^2 / int f^2 are beta_p^4 (so omega_p = beta_p^2 sqrt(EI/rho))
    /// and they are orthogonal, to the quadrature's rounding.
    #[test]
    fn beam_functions_are_orthogonal_with_the_roots_as_frequencies() {
        let l = 5.5;
        let rule = crate::model::quadrature::gauss_legendre(80, 0.0, l);
        for family in [ModeFamily::ClampedFree, ModeFamily::FreeFree] {
            let n = 6;
            for p in 1..=n {
                for q in 1..=n {
                    let (mut m, mut k) = (0.0, 0.0);
                    for &(x, w) in &rule {
                        let (a, b) = (family.beam_function(p, x, l), family.beam_function(q, x, l));
                        m += w * a.value * b.value;
                        k += w * a.curvature * b.curvature;
                    }
                    if p == q {
                        let beta4 = (family.frequency_parameter(p) / l).powi(4);
                        assert!((k / m - beta4).abs() < 1e-9 * beta4, "{family:?} {p}");
                        // The classical normalization: int f^2 = l.
                        assert!((m - l).abs() < 1e-9 * l, "{family:?} {p}: {m}");
                    } else {
                        assert!(m.abs() < 1e-10 * l, "{family:?} M[{p},{q}] = {m}");
                    }
                }
            }
        }
    }

    #[test]
    fn every_chain_shape_keeps_the_base_on_its_joint() {
        for family in ModeFamily::ALL {
            for p in [1, 3, 64] {
                assert!(
                    family.evaluate(p, 0.0, 4.0).value.abs() < 1e-12,
                    "{family:?} {p}"
                );
            }
        }
    }
}
