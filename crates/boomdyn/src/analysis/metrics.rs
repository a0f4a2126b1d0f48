//! Deviations of a flexible run from the rigid one (the seed's Figs. 3-6 in numbers).

use crate::simulation::Timeseries;
use serde::Serialize;

/// Largest differences between a flexible and a rigid run sampled on the same grid.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Deviations {
    /// max |theta2_flex - theta2_rigid| (rad); theta1 for a single boom.
    pub max_theta2: f64,
    /// max |px_flex - px_rigid| (m).
    pub max_px: f64,
    /// max |py_flex - py_rigid| (m).
    pub max_py: f64,
    /// max |q1_1| of the flexible run (m); 0 when boom 1 has no modes.
    pub max_q1_1: f64,
    /// Samples compared (the shorter run if one stopped early).
    pub samples: usize,
}

fn max_abs_diff(a: Option<&[f64]>, b: Option<&[f64]>) -> f64 {
    match (a, b) {
        (Some(a), Some(b)) => a
            .iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max),
        _ => f64::NAN,
    }
}

/// Compare `flexible` with `rigid` sample by sample.
pub fn compare(flexible: &Timeseries, rigid: &Timeseries) -> Deviations {
    let theta = if flexible.column("theta2").is_some() {
        "theta2"
    } else {
        "theta1"
    };
    Deviations {
        max_theta2: max_abs_diff(flexible.column(theta), rigid.column(theta)),
        max_px: max_abs_diff(flexible.column("px"), rigid.column("px")),
        max_py: max_abs_diff(flexible.column("py"), rigid.column("py")),
        max_q1_1: flexible
            .column("q1_1")
            .map_or(0.0, |q| q.iter().map(|v| v.abs()).fold(0.0, f64::max)),
        samples: flexible.len().min(rigid.len()),
    }
}
