//! Deflection compensation of the references: the choice, and the correction added to a
//! cylinder's reference.
//!
//! A compensated reference is y_c(t) = y(t) + delta(t), where y is the (shaped) reference of
//! the manoeuvre and delta the correction that the study computes on knots t_i = t_0 + i h
//! (`study::compensation`). Between the knots delta is the cubic spline through delta_i whose
//! slopes are zero at both ends (clamped), so delta, delta' and delta'' are continuous inside
//! and delta' is continuous at the ends; outside [t_0, t_n] delta holds its end value. The
//! spline's second derivatives M_i solve the tridiagonal system of a uniform clamped spline,
//!   2 M_0 + M_1 = 6 (delta_1 - delta_0) / h^2,
//!   M_{i-1} + 4 M_i + M_{i+1} = 6 (delta_{i+1} - 2 delta_i + delta_{i-1}) / h^2,
//!   M_{n-1} + 2 M_n = -6 (delta_n - delta_{n-1}) / h^2,
//! by the Thomas algorithm (diagonally dominant, so stable without pivoting).

use serde::{Deserialize, Serialize};

/// How the references are compensated for the deflection of the arm (`control.compensation`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Compensation {
    /// The references as the manoeuvre gives them.
    #[default]
    None,
    /// At every instant the references of the pose whose static equilibrium (elastic
    /// deflection and drive compression included) puts the platform on the commanded point.
    Static,
    /// The static references, corrected by iterative learning on the flexible arm's dynamics so
    /// that the platform follows the commanded path during the motion too.
    Dynamic,
}

impl Compensation {
    /// All choices, "none" first.
    pub const ALL: [Compensation; 3] = [
        Compensation::None,
        Compensation::Static,
        Compensation::Dynamic,
    ];

    /// Name used in files.
    pub fn name(self) -> &'static str {
        match self {
            Compensation::None => "none",
            Compensation::Static => "static",
            Compensation::Dynamic => "dynamic",
        }
    }

    /// Whether this is [`Compensation::None`].
    pub fn is_none(&self) -> bool {
        *self == Compensation::None
    }
}

impl std::str::FromStr for Compensation {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Compensation::ALL
            .into_iter()
            .find(|c| c.name() == s)
            .ok_or_else(|| {
                format!("compensation = \"{s}\": expected \"none\", \"static\" or \"dynamic\"")
            })
    }
}

/// The correction delta(t) of one reference (m): a clamped cubic spline on uniform knots (see
/// the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct Correction {
    /// First knot (s).
    start: f64,
    /// Knot spacing h (s).
    step: f64,
    /// delta_i (m).
    values: Vec<f64>,
    /// Second derivatives M_i at the knots (m/s^2).
    curvatures: Vec<f64>,
}

impl Correction {
    /// The spline through `values` (m) at the knots `start + i step` (s); needs two knots or
    /// more and `step > 0`.
    pub fn new(start: f64, step: f64, values: Vec<f64>) -> Correction {
        assert!(values.len() >= 2 && step > 0.0, "a spline needs two knots");
        let n = values.len() - 1;
        let h2 = step * step;
        // Tridiagonal rows (sub, diag, super, rhs) of the clamped spline.
        let mut diag = vec![4.0; n + 1];
        let mut rhs = vec![0.0; n + 1];
        diag[0] = 2.0;
        diag[n] = 2.0;
        rhs[0] = 6.0 * (values[1] - values[0]) / h2;
        rhs[n] = -6.0 * (values[n] - values[n - 1]) / h2;
        for i in 1..n {
            rhs[i] = 6.0 * (values[i + 1] - 2.0 * values[i] + values[i - 1]) / h2;
        }
        // Thomas algorithm with unit off-diagonals.
        for i in 1..=n {
            let w = 1.0 / diag[i - 1];
            diag[i] -= w;
            rhs[i] -= w * rhs[i - 1];
        }
        let mut curvatures = vec![0.0; n + 1];
        curvatures[n] = rhs[n] / diag[n];
        for i in (0..n).rev() {
            curvatures[i] = (rhs[i] - curvatures[i + 1]) / diag[i];
        }
        Correction {
            start,
            step,
            values,
            curvatures,
        }
    }

    /// delta_i at the knots (m).
    pub fn values(&self) -> &[f64] {
        &self.values
    }

    /// (delta, delta', delta'') at `t` (s) (m, m/s, m/s^2).
    pub fn sample(&self, t: f64) -> [f64; 3] {
        let n = self.values.len() - 1;
        let s = (t - self.start) / self.step;
        if s <= 0.0 {
            return [self.values[0], 0.0, 0.0];
        }
        if s >= n as f64 {
            return [self.values[n], 0.0, 0.0];
        }
        let i = (s.floor() as usize).min(n - 1);
        let h = self.step;
        let (a, b) = ((i + 1) as f64 - s, s - i as f64);
        let (y0, y1) = (self.values[i], self.values[i + 1]);
        let (m0, m1) = (self.curvatures[i], self.curvatures[i + 1]);
        let value = a * y0 + b * y1 + ((a * a * a - a) * m0 + (b * b * b - b) * m1) * h * h / 6.0;
        let rate = (y1 - y0) / h + ((1.0 - 3.0 * a * a) * m0 + (3.0 * b * b - 1.0) * m1) * h / 6.0;
        let acceleration = a * m0 + b * m1;
        [value, rate, acceleration]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The spline of a smooth bump (zero slope at both ends, as the correction of a motion
    /// that starts and ends at rest) stays within Hall and Meyer's bounds for the clamped cubic
    /// spline, (5/384, 1/24, 3/8) h^(4, 3, 2) max|f''''| for the value, rate and curvature
    /// (f = sin^2(pi t / 2), max|f''''| = pi^4 / 2, h = 0.1); it passes through the knots
    /// exactly and holds outside.
    #[test]
    fn the_clamped_spline_reproduces_a_smooth_bump_to_its_order() {
        let f = |t: f64| (std::f64::consts::FRAC_PI_2 * t).sin().powi(2);
        let h = 0.1;
        let values: Vec<f64> = (0..=20).map(|i| f(i as f64 * h)).collect();
        let s = Correction::new(0.0, h, values.clone());
        for (i, v) in values.iter().enumerate() {
            assert!((s.sample(i as f64 * h)[0] - v).abs() < 1e-14);
        }
        let pi = std::f64::consts::PI;
        let (mut e0, mut e1, mut e2) = (0.0f64, 0.0f64, 0.0f64);
        // Inside the knots: outside, the correction holds with zero rate and curvature.
        for k in 1..2000 {
            let t = k as f64 * 1e-3;
            let [v, d, dd] = s.sample(t);
            e0 = e0.max((v - f(t)).abs());
            e1 = e1.max((d - pi / 2.0 * (pi * t).sin()).abs());
            e2 = e2.max((dd - pi * pi / 2.0 * (pi * t).cos()).abs());
        }
        let f4 = pi.powi(4) / 2.0;
        assert!(
            e0 < 5.0 / 384.0 * h.powi(4) * f4 && e0 > 0.0,
            "value error {e0}"
        );
        assert!(e1 < h.powi(3) * f4 / 24.0, "rate error {e1}");
        assert!(e2 < 3.0 / 8.0 * h * h * f4, "curvature error {e2}");
        assert_eq!(s.sample(-1.0), [0.0, 0.0, 0.0]);
        assert_eq!(s.sample(3.0), [values[20], 0.0, 0.0]);
        // Continuity of the rate at a knot and of the curvature across it.
        let eps = 1e-9;
        let (l, r) = (s.sample(1.0 - eps), s.sample(1.0 + eps));
        assert!((l[1] - r[1]).abs() < 1e-6 && (l[2] - r[2]).abs() < 1e-6);
    }

    #[test]
    fn compensation_names_round_trip_and_a_bad_one_is_refused() {
        for c in Compensation::ALL {
            assert_eq!(c.name().parse::<Compensation>(), Ok(c));
        }
        let e = "exact".parse::<Compensation>().unwrap_err();
        assert!(e.contains("\"exact\"") && e.contains("\"static\""), "{e}");
    }
}
