//! One case run: the scenario's formulation with its drives as given, beside the rigid arm whose
//! driven cylinders follow the same references exactly (the ideal path), and the metrics of the
//! one against the other. [`run`] is what `boomdyn run` writes; [`compare`] adds the
//! deviations of the seed's Figs. 3-6 and needs a flexible formulation.
//!
//! A solver failure is not an error here: the run keeps the samples up to the time reached,
//! and [`RunResult::failure`] says why it stopped ([`crate::solve::SolveError::time_reached`]).

use super::case::{Case, CaseError, Drives, ShaperTuning};
use super::scenario::{PreparedRun, Scenario, ScenarioError};
use crate::analysis::checks::{assess, Assessment, Check, CheckName, Stability};
use crate::analysis::loads::LoadEnvelope;
use crate::analysis::metrics::{compare as deviations, motion_metrics, Deviations, MotionMetrics};
use crate::analysis::modal::ClosedLoop;
use crate::model::{Formulation, Model};
use crate::simulation::RunResult;
use std::ops::ControlFlow;

/// Which of the two runs of a case is being integrated, for progress reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// The scenario's formulation with its drives as given.
    Run,
    /// The rigid arm on the ideal path.
    Ideal,
}

/// Called with the stage and the time reached (s) at every output sample; `ControlFlow::Break`
/// interrupts the run there: it keeps its samples, and its
/// [`RunResult::failure`] is [`crate::solve::SolveError::Interrupted`] (the ideal twin, run after
/// it, is then interrupted at its first sample as long as the callback keeps breaking).
pub type Progress<'a> = &'a mut dyn FnMut(Stage, f64) -> ControlFlow<()>;

/// The progress callback of a caller that neither reports nor interrupts:
/// `run(&scenario, "name", &mut quiet)`.
pub fn quiet(_stage: Stage, _t: f64) -> ControlFlow<()> {
    ControlFlow::Continue(())
}

/// A case and its rigid, ideally tracked twin.
#[derive(Debug, Clone)]
pub struct RunOutcome {
    /// The scenario as run (its formulation is that of [`RunOutcome::run`]).
    pub scenario: Scenario,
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
    /// The static start of each hydraulic cylinder (holding spool and pressures).
    pub hydraulic_start: Vec<super::case::HydraulicStart>,
    /// The compiled model of [`RunOutcome::run`], for its internal loads at every sample
    /// ([`crate::analysis::loads::LoadSampler`], loads.csv).
    pub model: Model,
    /// The envelope of its internal loads: peaks, where and when, dynamic factors, stresses.
    pub envelope: LoadEnvelope,
    /// The stability of the machine, when the scenario has a `[stability]` table.
    pub stability: Option<Stability>,
    /// The design checks of the run against the scenario's limits.
    pub checks: Vec<Check>,
}

impl RunOutcome {
    /// The checks that failed.
    pub fn failed_checks(&self) -> impl Iterator<Item = &Check> {
        self.checks.iter().filter(|c| !c.passed)
    }

    /// The check `name`, if the run has it (the stability margin needs a `[stability]` table).
    pub fn check(&self, name: CheckName) -> Option<&Check> {
        self.checks.iter().find(|c| c.name == name)
    }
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

/// A scenario validated and both runs of its case set up (equilibrium start, hydraulic rest
/// states and strokes, shaper tuning), ready to integrate: what [`run`] does before it
/// integrates, for a caller that has something to do in between (make the output folder).
pub struct SetUp {
    scenario: Scenario,
    origin: String,
    prepared: PreparedRun,
    case: Case,
    twin: Case,
}

impl SetUp {
    /// Validate `scenario` and set up the scenario's formulation with its drives and the rigid,
    /// ideally tracked twin; `origin` names the scenario in errors.
    pub fn new(scenario: &Scenario, origin: &str) -> Result<SetUp, ScenarioError> {
        let prepared = scenario.prepare(origin)?;
        let case = prepared
            .case(prepared.formulation, Drives::AsGiven)
            .map_err(setup(origin))?;
        let twin = prepared
            .case(Formulation::Rigid, Drives::Ideal)
            .map_err(setup(origin))?;
        for c in [&case, &twin] {
            refuse_failing_start(scenario, origin, c)?;
        }
        Ok(SetUp {
            scenario: scenario.clone(),
            origin: origin.to_string(),
            prepared,
            case,
            twin,
        })
    }

    /// When the first reference starts moving (s); 0 without a manoeuvre.
    pub(crate) fn motion_start(&self) -> f64 {
        self.case.actuation.motion_start()
    }

    /// The closed loop at rest at the manoeuvre's final pose (its oscillatory modes, lowest
    /// first): what the shaper cancels and what active damping damps. The pose is the
    /// commanded one, also when the references are compensated.
    pub(crate) fn final_modes(&self) -> Result<ClosedLoop, ScenarioError> {
        // At the commanded final pose: the references without their deflection compensation.
        let commanded: Vec<_> = self
            .case
            .actuation
            .references
            .iter()
            .map(crate::control::Reference::uncompensated)
            .collect();
        self.prepared
            .final_modes(&commanded)
            .map(|(_, spectrum)| spectrum)
            .map_err(setup(&self.origin))
    }

    /// Integrate both runs and measure the one against the other.
    pub fn run(self, progress: Progress<'_>) -> Result<RunOutcome, ScenarioError> {
        let (grid, solver) = (self.prepared.grid, &self.prepared.solver);
        let run = self
            .case
            .simulate(grid, solver, &mut |t| progress(Stage::Run, t))
            .map_err(setup(&self.origin))?;
        self.finish(run, progress)
    }

    /// [`SetUp::run`] of two set-ups (two cases of a sweep), their flexible runs at once
    /// ([`Case::simulate_pair`]): each outcome is the one it has alone.
    pub(crate) fn run_pair(pair: [SetUp; 2]) -> [Result<RunOutcome, ScenarioError>; 2] {
        let [a, b] = pair;
        let [run_a, run_b] = Case::simulate_pair(
            [&a.case, &b.case],
            [a.prepared.grid, b.prepared.grid],
            [&a.prepared.solver, &b.prepared.solver],
        );
        let finish = |set_up: SetUp, run: Result<RunResult, CaseError>| match run {
            Ok(run) => set_up.finish(run, &mut quiet),
            Err(e) => Err(setup(&set_up.origin)(e)),
        };
        [finish(a, run_a), finish(b, run_b)]
    }

    /// The rest of a run after the flexible run `run`: the rigid twin, the metrics, the loads
    /// and the design checks.
    fn finish(self, run: RunResult, progress: Progress<'_>) -> Result<RunOutcome, ScenarioError> {
        let SetUp {
            scenario,
            origin,
            prepared,
            case,
            twin,
        } = self;
        let (grid, solver) = (prepared.grid, &prepared.solver);
        let ideal = twin
            .simulate(grid, solver, &mut |t| progress(Stage::Ideal, t))
            .map_err(setup(&origin))?;
        let motion = [case.actuation.motion_start(), case.actuation.motion_end()];
        let metrics = motion_metrics(&run.results, &ideal.results, motion);
        let sections: Vec<_> = prepared.arm.booms.iter().map(|b| b.section).collect();
        let Assessment {
            envelope,
            stability,
            checks,
        } = assess(
            &case.model,
            &run.results,
            &metrics,
            &prepared.checks,
            prepared.stability.as_ref(),
            &sections,
        );
        Ok(RunOutcome {
            scenario,
            run,
            ideal,
            metrics,
            shaper: case.tuning,
            initial_forces: case.initial_forces,
            hydraulic_start: case.hydraulic_start,
            model: case.model,
            envelope,
            stability,
            checks,
        })
    }
}

/// Refuse `case` of `scenario` if its equations of motion cannot be evaluated at its initial
/// state (t = 0), naming the scenario's most extreme number as the likely cause: before
/// anything is integrated or written.
pub(crate) fn refuse_failing_start(
    scenario: &Scenario,
    origin: &str,
    case: &Case,
) -> Result<(), ScenarioError> {
    let Some(reason) = case.initial_failure(0.0).map_err(setup(origin))? else {
        return Ok(());
    };
    let (field, value) = scenario
        .extreme_input()
        .unwrap_or_else(|| ("platform.mass".into(), scenario.platform.mass));
    Err(ScenarioError::InitialState {
        origin: origin.to_string(),
        reason,
        field,
        value,
    })
}

/// Run `scenario` and its rigid, ideally tracked twin; `origin` names the scenario in errors.
pub fn run(
    scenario: &Scenario,
    origin: &str,
    progress: Progress<'_>,
) -> Result<RunOutcome, ScenarioError> {
    SetUp::new(scenario, origin)?.run(progress)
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
    compare_set_up(SetUp::new(scenario, origin)?, progress)
}

/// [`compare`] of a case already set up (its scenario checked with [`comparable`]).
pub fn compare_set_up(set_up: SetUp, progress: Progress<'_>) -> Result<Comparison, CompareError> {
    let outcome = set_up.run(progress)?;
    let deviations = deviations(&outcome.run.results, &outcome.ideal.results);
    Ok(Comparison {
        outcome,
        deviations,
    })
}
