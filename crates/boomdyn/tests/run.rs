//! The `run` and `compare` entries: a case against its rigid, ideally tracked twin.

mod common;

use boomdyn::simulation::Results;
use boomdyn::solve::SolveError;
use boomdyn::study::run::{compare, run, CompareError, Stage};
use common::{max_difference, preset_until};
use std::ops::ControlFlow;

/// Every channel has one value per sample time.
fn assert_complete(r: &Results) {
    let n = r.time.len();
    assert!(n > 0);
    for c in r.columns() {
        assert_eq!(c.values.len(), n, "{}", c.name);
    }
}

/// The rigid twin of `hold` stays at its pose (its cylinders push with the hold forces), the
/// metrics are those of the typed channels recomputed here, and progress reaches the end of
/// both stages.
#[test]
fn run_gives_the_case_its_twin_and_the_metrics_of_the_one_against_the_other() {
    let scenario = preset_until("hold", 0.5);
    let mut reached = [0.0f64; 2];
    let outcome = run(&scenario, "hold", &mut |stage, t| {
        match stage {
            Stage::Run => reached[0] = t,
            Stage::Ideal => reached[1] = t,
        }
        ControlFlow::Continue(())
    })
    .unwrap();
    assert_eq!(reached, [0.5, 0.5]);
    let (r, ideal) = (&outcome.run.results, &outcome.ideal.results);
    assert_complete(r);
    assert_complete(ideal);
    assert!(outcome.run.failure.is_none() && outcome.ideal.failure.is_none());
    assert_eq!(
        r.booms[0].modes.len(),
        2,
        "paper formulation, 2 modes per boom"
    );
    assert!(ideal.booms.iter().all(|b| b.modes.is_empty()), "rigid twin");
    for (b, pose) in ideal.booms.iter().zip([2.09, 0.52]) {
        assert!(b.angle.iter().all(|a| (a - pose).abs() < 1e-9));
    }
    for (c, f0) in ideal.cylinders.iter().zip(&outcome.initial_forces) {
        assert!(max_difference(&c.force, &vec![*f0; c.force.len()]) < 1e-6 * f0.abs());
    }
    let deviation = (0..r.len())
        .map(|i| {
            (r.platform.x[i] - ideal.platform.x[i]).hypot(r.platform.y[i] - ideal.platform.y[i])
        })
        .fold(0.0, f64::max);
    assert_eq!(outcome.metrics.platform_max_deviation_m, deviation);
    assert!(deviation > 1e-4, "the flexible arm sags: {deviation} m");
}

/// A progress callback that breaks interrupts the run at that sample: the samples up to it are
/// kept and complete, the failure says where, and the twin stops at its first sample while the
/// callback keeps breaking.
#[test]
fn a_progress_callback_that_breaks_interrupts_the_run_and_keeps_its_samples() {
    let scenario = preset_until("hold", 1.0);
    // Like an interruption flag: once set, it stays.
    let mut interrupted = false;
    let outcome = run(&scenario, "hold", &mut |_, t| {
        interrupted |= t >= 0.25;
        if interrupted {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    })
    .unwrap();
    let r = &outcome.run.results;
    assert_complete(r);
    assert_eq!(
        outcome.run.failure,
        Some(SolveError::Interrupted { t: r.t_reached() })
    );
    assert!((r.t_reached() - 0.25).abs() < 1e-9, "{}", r.t_reached());
    assert_eq!(
        outcome.ideal.failure,
        Some(SolveError::Interrupted { t: 0.0 })
    );
    assert_eq!(outcome.ideal.results.len(), 1);
}

/// `solver.max_wall_time` stops a run like `max_steps` does: the samples up to then kept, the
/// failure saying why and where.
#[test]
fn the_wall_time_limit_stops_a_run_and_keeps_its_samples() {
    let mut scenario = preset_until("hold", 1000.0);
    scenario.solver.max_wall_time = Some(0.02);
    let outcome = run(&scenario, "hold", &mut boomdyn::study::run::quiet).unwrap();
    let r = &outcome.run.results;
    assert_complete(r);
    match &outcome.run.failure {
        Some(SolveError::WallTime { t, limit }) => {
            assert_eq!(*limit, 0.02);
            assert!(r.t_reached() <= *t && *t < 1000.0);
        }
        other => panic!("{other:?}"),
    }
    let mut bad = preset_until("hold", 1.0);
    bad.solver.max_wall_time = Some(-1.0);
    let e = bad.validate("t").unwrap_err().to_string();
    assert!(
        e.contains("solver.max_wall_time = -1: expected a finite number > 0"),
        "{e}"
    );
}

/// A solver that gives up keeps the samples up to where it stopped and says when.
#[test]
fn a_solver_failure_keeps_the_samples_and_the_time_reached() {
    let mut scenario = preset_until("hold", 1.0);
    scenario.solver.max_steps = 200;
    let outcome = run(&scenario, "hold", &mut boomdyn::study::run::quiet).unwrap();
    let failure = outcome.run.failure.expect("200 steps do not reach 1 s");
    assert!(
        matches!(failure, SolveError::TooManySteps { steps: 200, .. }),
        "{failure}"
    );
    let r = &outcome.run.results;
    assert_complete(r);
    assert!(r.t_reached() > 0.0 && r.t_reached() < 1.0);
    assert!(failure.time_reached() >= r.t_reached(), "{failure}");
    assert!(failure.time_reached() - r.t_reached() < scenario.time.dt_out + 1e-3);
}

/// compare adds the deviations of Figs. 3-6, read from the same channels, and refuses a case
/// without deflection with a typed error.
#[test]
fn compare_measures_the_flexible_arm_against_the_rigid_one() {
    let scenario = preset_until("hold", 0.3);
    let c = compare(&scenario, "hold", &mut boomdyn::study::run::quiet).unwrap();
    let (f, r) = (&c.outcome.run.results, &c.outcome.ideal.results);
    assert_eq!(
        c.deviations.max_py,
        max_difference(&f.platform.y, &r.platform.y)
    );
    assert_eq!(
        c.deviations.max_theta2,
        max_difference(&f.booms[1].angle, &r.booms[1].angle)
    );
    assert_eq!(c.deviations.max_q1_1, f.max_first_mode());
    let mut rigid = scenario.clone();
    rigid.formulation = boomdyn::model::Formulation::Rigid;
    assert!(matches!(
        compare(&rigid, "t", &mut boomdyn::study::run::quiet),
        Err(CompareError::RigidFormulation)
    ));
    let mut stiff = scenario;
    stiff.set_modes(0);
    assert!(matches!(
        compare(&stiff, "t", &mut boomdyn::study::run::quiet),
        Err(CompareError::NoModes)
    ));
}
