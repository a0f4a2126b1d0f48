//! Convergence with the number of modes: the same case run with more and more modes per boom,
//! each against one rigid run, with the first natural frequencies of each basis; optionally each
//! count also with static-correction modes on every boom, to compare the bases against the
//! finest sine-only run.

use super::scenario::{Scenario, ScenarioError};
use crate::analysis::frequencies_at;
use crate::analysis::loads::{LoadSampler, DEFAULT_SECTIONS};
use crate::analysis::CylinderModel;
use crate::model::Formulation;
use serde::Serialize;
use std::time::Instant;

/// One line of a convergence study.
#[derive(Debug, Clone, Serialize)]
pub struct ConvergenceRow {
    /// Dynamic modes per boom.
    pub modes: usize,
    /// Correction modes in the whole model (0: the family's modes only).
    pub correction_modes: usize,
    /// First four natural frequencies at the static equilibrium of the initial pose, cylinders
    /// locked (Hz).
    pub frequencies_hz: Vec<f64>,
    /// max over time of |P_flexible - P_rigid| (m).
    pub max_platform_deviation_m: f64,
    /// max over time and booms of |v_k(x)| (m). Sine modes do not move the boom tips in their
    /// chord frames, so this is the largest deflection along the booms.
    pub max_deflection_m: f64,
    /// max over time, booms and sections (64 per boom and every attachment) of |EI v_k''| from
    /// the modes (N m).
    pub max_bending_moment_nm: f64,
    /// max over time, booms and sections (21 per boom and every attachment) of |M| by force
    /// summation on the free body beyond the section (`analysis::loads`, N m): exact at the
    /// cylinders' point loads, where the mode series smooths.
    pub max_section_moment_nm: f64,
    /// Wall time of the flexible run (s).
    pub wall_time_s: f64,
    /// Solver steps of the flexible run.
    pub steps: usize,
    /// The solver's error, if the run stopped early.
    pub failure: Option<String>,
}

/// Run `scenario` (flexible formulation as given) with each mode count of `modes` (ascending),
/// against one rigid run, and analyse its modes; with `corrections`, every count but the last is
/// also run with correction modes on every boom (that row follows the count's plain row, and the
/// last row stays the finest plain basis, the reference). `progress(n)` is called before each
/// run.
pub fn convergence_study(
    scenario: &Scenario,
    origin: &str,
    modes: &[usize],
    corrections: bool,
    progress: &mut dyn FnMut(usize),
) -> Result<Vec<ConvergenceRow>, ScenarioError> {
    let base = scenario.prepare(origin)?;
    let invalid = |source| ScenarioError::Setup {
        origin: origin.to_string(),
        source,
    };
    let (_, rigid) = base
        .simulate(Formulation::Rigid, &mut crate::simulation::unobserved)
        .map_err(invalid)?;
    let rigid_p = (rigid.results.platform.x, rigid.results.platform.y);
    let mut rows = Vec::new();
    let last = modes.len().saturating_sub(1);
    let runs = modes.iter().enumerate().flat_map(|(i, &n)| {
        let with = corrections && i < last;
        std::iter::once((n, false)).chain(with.then_some((n, true)))
    });
    for (n, with_corrections) in runs {
        progress(n);
        let mut s = scenario.clone();
        s.set_modes(n);
        for b in &mut s.booms {
            b.correction_modes = with_corrections;
        }
        let prepared = s.prepare(origin)?;
        let frequencies_hz = frequencies_at(
            &prepared
                .analysis_arm()
                .map_err(|source| ScenarioError::Invalid {
                    origin: origin.to_string(),
                    source,
                })?,
            prepared.formulation,
            CylinderModel::Locked,
            &s.initial.theta,
            4,
        );
        let start = Instant::now();
        let (model, run) = prepared
            .simulate(prepared.formulation, &mut crate::simulation::unobserved)
            .map_err(invalid)?;
        let wall_time_s = start.elapsed().as_secs_f64();
        let (mut max_deflection, mut max_moment, mut max_section): (f64, f64, f64) =
            (0.0, 0.0, 0.0);
        let r = &run.results;
        let mut loads = LoadSampler::new(&model, DEFAULT_SECTIONS);
        for i in 0..r.len() {
            let z = r.z(i);
            max_deflection = max_deflection.max(model.max_deflection(&z));
            max_moment = max_moment.max(model.max_bending_moment(&z));
            let sample = loads.sample(r, i);
            for s in &sample.sections {
                max_section = max_section.max(s[2].abs());
            }
        }
        let correction_modes = model
            .bases()
            .iter()
            .map(|b| b.correction_frequencies_hz.len())
            .sum();
        let (px, py) = (&r.platform.x, &r.platform.y);
        let deviation = px
            .iter()
            .zip(py)
            .zip(rigid_p.0.iter().zip(&rigid_p.1))
            .map(|((x, y), (xr, yr))| (x - xr).hypot(y - yr))
            .fold(0.0, f64::max);
        rows.push(ConvergenceRow {
            modes: n,
            correction_modes,
            frequencies_hz,
            max_platform_deviation_m: deviation,
            max_deflection_m: max_deflection,
            max_bending_moment_nm: max_moment,
            max_section_moment_nm: max_section,
            wall_time_s,
            steps: run.statistics.steps,
            failure: run.failure.map(|e| e.to_string()),
        });
    }
    Ok(rows)
}
