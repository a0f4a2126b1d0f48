//! Ritz (assumed) mode shapes of a boom in its floating chord frame.
//!
//! The deflection of boom k along its normal n_k is v_k(x, t) = sum_p q_kp phi_p(x)
//! (seed eq. 8). The seed uses pinned-pinned sines phi_p(x) = sin(p pi x / l); the family is an
//! enum so that other shapes (cantilever, free-free) can be added without touching the equations.

use serde::{Deserialize, Serialize};

/// A family of mode shapes on a boom of length `l` (m).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum ModeFamily {
    /// phi_p(x) = sin(p pi x / l): the seed's modes, zero deflection at both ends (eq. 8).
    #[default]
    PinnedPinnedSine,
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
    /// Mode `p` (1-based, as in the paper) at abscissa `x` (m) of a boom of length `length` (m).
    pub fn evaluate(self, p: usize, x: f64, length: f64) -> ModeValue {
        match self {
            ModeFamily::PinnedPinnedSine => {
                let k = p as f64 * std::f64::consts::PI / length;
                let (s, c) = (k * x).sin_cos();
                ModeValue {
                    value: s,
                    slope: k * c,
                    curvature: -k * k * s,
                }
            }
        }
    }

    /// Short name used in scenario files.
    pub fn name(self) -> &'static str {
        match self {
            ModeFamily::PinnedPinnedSine => "pinned-pinned-sine",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sine_mode_derivatives_match_finite_differences() {
        let (l, x, h) = (7.5, 2.3, 1e-4);
        for p in 1..=6 {
            let f = |x| ModeFamily::PinnedPinnedSine.evaluate(p, x, l);
            let m = f(x);
            let slope_fd = (f(x + h).value - f(x - h).value) / (2.0 * h);
            let curv_fd = (f(x + h).slope - f(x - h).slope) / (2.0 * h);
            // Central differences: error ~ h^2 k^3 / 6 with k = p pi / l <= 2.6 1/m -> < 1e-7.
            assert!((m.slope - slope_fd).abs() < 1e-7, "p = {p}");
            assert!((m.curvature - curv_fd).abs() < 1e-7, "p = {p}");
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
}
