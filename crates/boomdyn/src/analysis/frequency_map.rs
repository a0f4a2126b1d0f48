//! Natural frequencies over the working range: the first frequencies at the static equilibrium
//! of each pose of a grid, in parallel.

use super::modal::{modal_analysis, CylinderModel};
use crate::model::{Arm, Formulation};
use rayon::prelude::*;

/// The first `count` natural frequencies (Hz) of `arm` at the static equilibrium of `pose`
/// (NaN where the equilibrium is not found or a mode is unstable).
pub fn frequencies_at(
    arm: &Arm,
    formulation: Formulation,
    cylinders: CylinderModel,
    pose: &[f64],
    count: usize,
) -> Vec<f64> {
    let attempt = || -> Option<Vec<f64>> {
        let modes = modal_analysis(arm, formulation, pose, cylinders)
            .ok()?
            .modes;
        Some(
            (0..count)
                .map(|i| {
                    modes
                        .get(i)
                        .and_then(|m| m.frequency_hz)
                        .unwrap_or(f64::NAN)
                })
                .collect(),
        )
    };
    attempt().unwrap_or_else(|| vec![f64::NAN; count])
}

/// The first two natural frequencies (Hz) over the grid theta1 x theta2 (rad), row by row in
/// theta2 (`values[j * theta1.len() + i]`), computed in parallel on all cores. Only the first
/// two boom angles vary; further booms keep the angles of `rest`.
pub fn frequency_map(
    arm: &Arm,
    formulation: Formulation,
    cylinders: CylinderModel,
    theta1: &[f64],
    theta2: &[f64],
    rest: &[f64],
) -> (Vec<f64>, Vec<f64>) {
    let poses: Vec<Vec<f64>> = theta2
        .iter()
        .flat_map(|t2| {
            theta1.iter().map(move |t1| {
                let mut pose = rest.to_vec();
                pose[0] = *t1;
                if pose.len() > 1 {
                    pose[1] = *t2;
                }
                pose
            })
        })
        .collect();
    let f: Vec<Vec<f64>> = poses
        .par_iter()
        .map(|pose| frequencies_at(arm, formulation, cylinders, pose, 2))
        .collect();
    (
        f.iter().map(|v| v[0]).collect(),
        f.iter().map(|v| v[1]).collect(),
    )
}
