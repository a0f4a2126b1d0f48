//! One case run: the scenario's formulation with its drives as given, beside the rigid arm whose
//! driven cylinders follow the same references exactly (the ideal path), and the metrics of the
//! one against the other. [`run`] is what `boomdyn run` writes; [`compare`] adds the
//! deviations of the seed's Figs. 3-6 and needs a flexible formulation.
//!
//! A solver failure is not an error here: the run keeps the samples up to the time reached,
//! and [`RunResult::failure`] says why it stopped ([`crate::solve::SolveError::time_reached`]).

use super::case::{CaseError, Drives, ShaperTuning};
use super::scenario::{PreparedRun, Scenario, ScenarioError};
use crate::analysis::metrics::{compare as deviations, motion_metrics, Deviations, MotionMetrics};
use crate::model::Formulation;
use crate::simulation::RunResult;

/// Which of the two runs of a case is being integrated, for progress reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// The scenario's formulation with its drives as given.
    Run,
    /// The rigid arm on the ideal path.
    Ideal,
}

/// Called with the stage and the time reached (s) at every output sample.
pub type Progress<'a> = &'a mut dyn FnMut(Stage, f64);

/// A case and its rigid, ideally tracked twin.
#[derive(Debug, Clone)]
pub struct RunOutcome {
    /// The scenario as run.
    pub scenario: Scenario,
    /// The formulation of [`RunOutcome::run`].
    pub formulation: Formulation,
    /// The scenario's formulation with its drives as given.
    pub run: RunResult,
    /// The rigid arm with every driven cylinder an ideal servo on the same references (the
    /// rigid arm itself when every cylinder is passive).
    pub ideal: RunResult,
    /// The run against the ideal path: platform deviation, residual vibration, cylinder loads.
    pub metrics: MotionMetrics,
    /// How the input shaper was tuned, if shaping is on.
    pub shaper: Option<ShaperTuning>,
    /// Cylinder forces at t = 0 (N): the hold or given preloads.
    pub initial_forces: Vec<f64>,
}

/// A flexible case against the rigid arm: [`RunOutcome`] and the deviations of Figs. 3-6.
#[derive(Debug, Clone)]
pub struct Comparison {
    /// The flexible run ([`RunOutcome::run`]) and the rigid one ([`RunOutcome::ideal`]).
    pub outcome: RunOutcome,
    /// Flexible minus rigid, sample by sample.
    pub deviations: Deviations,
}

/// Why a comparison cannot be made.
#[derive(Debug, thiserror::Error)]
pub enum CompareError {
    /// The scenario is invalid or cannot be set up.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The scenario's formulation has no deflection.
    #[error(
        "formulation = \"rigid\": compare needs a flexible formulation, \"full\" or \"paper\""
    )]
    RigidFormulation,
    /// No boom has modes.
    #[error("every boom has modes = 0: compare needs a flexible model, with modes >= 1 on at least one boom")]
    NoModes,
}

fn setup(origin: &str) -> impl Fn(CaseError) -> ScenarioError + '_ {
    move |source| ScenarioError::Setup {
        origin: origin.to_string(),
        source,
    }
}

/// Integrate `prepared` in `formulation` with `drives`.
fn integrate(
    prepared: &PreparedRun,
    formulation: Formulation,
    drives: Drives,
    origin: &str,
    progress: &mut dyn FnMut(f64),
) -> Result<(super::case::Case, RunResult), ScenarioError> {
    let case = prepared.case(formulation, drives).map_err(setup(origin))?;
    let run = case
        .simulate(prepared.grid, &prepared.solver, progress)
        .map_err(setup(origin))?;
    Ok((case, run))
}

/// Run `scenario` and its rigid, ideally tracked twin; `origin` names the scenario in errors.
pub fn run(
    scenario: &Scenario,
    origin: &str,
    progress: Progress<'_>,
) -> Result<RunOutcome, ScenarioError> {
    let prepared = scenario.prepare(origin)?;
    let formulation = prepared.formulation;
    let (case, run) = integrate(&prepared, formulation, Drives::AsGiven, origin, &mut |t| {
        progress(Stage::Run, t)
    })?;
    let (_, ideal) = integrate(
        &prepared,
        Formulation::Rigid,
        Drives::Ideal,
        origin,
        &mut |t| progress(Stage::Ideal, t),
    )?;
    let metrics = motion_metrics(&run.results, &ideal.results, case.actuation.motion_end());
    Ok(RunOutcome {
        scenario: scenario.clone(),
        formulation,
        run,
        ideal,
        metrics,
        shaper: case.tuning,
        initial_forces: case.initial_forces,
    })
}

/// Whether `scenario` has deflection to compare: a flexible formulation and modes on some boom.
pub fn comparable(scenario: &Scenario) -> Result<(), CompareError> {
    if scenario.formulation == Formulation::Rigid {
        return Err(CompareError::RigidFormulation);
    }
    if scenario.booms.iter().all(|b| b.modes == 0) {
        return Err(CompareError::NoModes);
    }
    Ok(())
}

/// Run the flexible `scenario` against the rigid arm (the ideally tracked twin on a manoeuvre):
/// [`run`] with the deviations of the seed's Figs. 3-6.
pub fn compare(
    scenario: &Scenario,
    origin: &str,
    progress: Progress<'_>,
) -> Result<Comparison, CompareError> {
    comparable(scenario)?;
    let outcome = run(scenario, origin, progress)?;
    let deviations = deviations(&outcome.run.results, &outcome.ideal.results);
    Ok(Comparison {
        outcome,
        deviations,
    })
}
