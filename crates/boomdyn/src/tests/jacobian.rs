//! The exact Jacobian-vector products of forward-mode automatic differentiation against central
//! differences of the f64 right-hand side, for every kind of drive: passive cylinders (`hold`,
//! `paper` and `full`), stroke servos (the rigid ideal twin and a flexible arm) and valve-
//! controlled hydraulics with active damping (`luffing`); and their use by the implicit solvers.

use super::common::uniform;
use crate::dynamics::DynamicsError;
use crate::model::{Drive, Formulation};
use crate::simulation::ArmSystem;
use crate::solve::{Method, OdeSystem, OutputGrid, SolverSettings};
use crate::study::case::Drives;
use crate::study::control::default_active_damping;
use crate::study::preset;

/// The driven system of `preset` in `formulation` with `drives`, its x(0), and a time inside
/// the manoeuvre (references moving) if there is one.
fn case(
    name: &str,
    formulation: Formulation,
    drives: Drives,
    edit: impl Fn(&mut crate::study::Scenario),
) -> (ArmSystem, Vec<f64>, f64) {
    let mut s = preset(name).unwrap();
    edit(&mut s);
    let prepared = s.prepare("test").unwrap();
    let case = prepared.case(formulation, drives).unwrap();
    let (start, end) = (case.actuation.motion_start(), case.actuation.motion_end());
    let t = start + 0.4 * (end - start);
    (
        ArmSystem::driven(case.model, case.actuation).unwrap(),
        case.x0,
        t,
    )
}

/// Largest error of the exact J v against the central difference
///   (g(x + h v) - g(x - h v)) / 2h,   error ~ h^2 |g'''| |v|^3 / 6 + macheps |g| / h,
/// over random directions v_i = r_i (1 + |x_i|) (relative steps, since the states mix radians,
/// metres, MPa and newtons) at random states x = x0 + 0.01 r (1 + |x0|) near x(0) with rates
/// switched on. Each component's error is measured against the largest single term
/// |J_ij v_j| of its product (from the exact Jacobian), which bounds the cancellation inside
/// it, so that no component can hide under the scale of another.
fn worst_relative_error(system: &ArmSystem, x0: &[f64], t: f64, seed: u64, h: f64) -> f64 {
    let n = system.dimension();
    let mut random = uniform(seed);
    let mut worst: f64 = 0.0;
    for _state in 0..3 {
        let x: Vec<f64> = x0
            .iter()
            .map(|&xi| xi + 0.01 * random() * (1.0 + xi.abs()))
            .collect();
        // The exact Jacobian, column by column, for the term scales.
        let jacobian = system.jacobian(t, &x).expect("a finite Jacobian");
        for _direction in 0..4 {
            let v: Vec<f64> = x.iter().map(|&xi| random() * (1.0 + xi.abs())).collect();
            let mut exact = vec![0.0; n];
            assert!(system.jacobian_vector_product(t, &x, &v, &mut exact));
            let shifted = |sign: f64| {
                let xs: Vec<f64> = x.iter().zip(&v).map(|(a, b)| a + sign * h * b).collect();
                let mut g = vec![0.0; n];
                system.rhs(t, &xs, &mut g);
                g
            };
            let (plus, minus) = (shifted(1.0), shifted(-1.0));
            for i in 0..n {
                let difference = (plus[i] - minus[i]) / (2.0 * h);
                let scale = (0..n)
                    .map(|j| (jacobian[(i, j)] * v[j]).abs())
                    .fold(0.0, f64::max);
                assert!(exact[i].is_finite() && difference.is_finite());
                if scale > 0.0 {
                    worst = worst.max((exact[i] - difference).abs() / scale);
                } else {
                    // Structurally zero: both must vanish.
                    assert_eq!(exact[i], 0.0, "component {i}");
                    assert!(difference.abs() < 1e-12, "component {i}: {difference}");
                }
            }
        }
    }
    worst
}

/// The exact products against central differences with relative steps h = 1e-4 and 1e-5.
/// Both are truncation-bound (rounding is ~macheps / h = 2e-11 of the term scale): measured
/// worst errors 1.7e-7 -> 1.7e-9 (`hold`), 3.6e-8 -> 2.8e-10 (rigid on servos), 9.7e-8 -> 9.7e-10
/// (flexible on servos), 3.5e-6 -> 3.5e-8 (hydraulic, where the filtered damping signal in N
/// takes steps of ~1 N), falling like h^2 and growing again below h = 1e-6 by rounding. So the
/// differences converge at second order to the exact products: the check asks for a fall by
/// 30 (of the 100 that h^2 gives) and for an error below 1e-7 at h = 1e-5. A wrong or missing
/// term would leave an error of its own size at both steps.
fn assert_exact(label: &str, system: &ArmSystem, x0: &[f64], t: f64, seed: u64) {
    let coarse = worst_relative_error(system, x0, t, seed, 1e-4);
    let fine = worst_relative_error(system, x0, t, seed, 1e-5);
    eprintln!("{label}: {coarse:.2e} at h = 1e-4, {fine:.2e} at h = 1e-5");
    assert!(fine < 1e-7, "{label}: {fine:e}");
    assert!(fine < coarse / 30.0, "{label}: {coarse:e} -> {fine:e}");
}

#[test]
fn exact_products_match_central_differences_with_passive_cylinders() {
    for formulation in [Formulation::Paper, Formulation::Full] {
        let (system, x0, t) = case("hold", formulation, Drives::AsGiven, |_| {});
        assert_exact(&format!("hold {formulation}"), &system, &x0, t, 17);
    }
}

#[test]
fn exact_products_match_central_differences_with_stroke_drives() {
    let (system, x0, t) = case("luffing", Formulation::Rigid, Drives::Ideal, |_| {});
    assert_exact("rigid ideal twin", &system, &x0, t, 23);
    let servos = |s: &mut crate::study::Scenario| {
        for c in &mut s.cylinders {
            c.drive = Drive::Stroke {};
        }
    };
    let (system, x0, t) = case("luffing", Formulation::Full, Drives::AsGiven, servos);
    assert_exact("flexible arm on stroke servos", &system, &x0, t, 29);
}

#[test]
fn exact_products_match_central_differences_with_hydraulic_drives_and_active_damping() {
    let damped = |s: &mut crate::study::Scenario| {
        s.control.active_damping = Some(default_active_damping(s.cylinders.len()));
    };
    let (system, x0, t) = case("luffing", Formulation::Full, Drives::AsGiven, damped);
    assert!(system.dimension() > 2 * 6, "hydraulic states are part of x");
    assert_exact("hydraulic luffing, active damping", &system, &x0, t, 31);
}

/// A non-finite state, and an evaluation that fails inside (a modal coordinate so large that
/// the strain force overflows), give NaN products and record why; a good product clears it.
#[test]
fn a_failed_product_is_nan_and_reports_why() {
    let (system, x0, t) = case("hold", Formulation::Full, Drives::AsGiven, |_| {});
    let n = system.dimension();
    let ones = vec![1.0; n];
    let mut jv = vec![0.0; n];
    let mut nan_state = x0.clone();
    nan_state[0] = f64::NAN;
    assert!(system.jacobian_vector_product(t, &nan_state, &ones, &mut jv));
    assert!(jv.iter().all(|v| v.is_nan()));
    assert!(system.failure().is_some());
    assert!(system.jacobian_vector_product(t, &x0, &ones, &mut jv));
    assert!(jv.iter().all(|v| v.is_finite()) && system.failure().is_none());
    let mut overflowing = x0.clone();
    overflowing[2] = 1e300; // q1_1 (m): K q overflows to infinity
    assert!(system.jacobian_vector_product(t, &overflowing, &ones, &mut jv));
    assert!(jv.iter().all(|v| v.is_nan()));
    // In `full` the mass matrix overflows first: either reason will do, as long as one is kept.
    let reason = system.failure().expect("the failure is recorded");
    assert!(
        matches!(
            reason,
            DynamicsError::NonFinite | DynamicsError::MassMatrixNotPositiveDefinite
        ),
        "{reason}"
    );
}

/// The implicit methods form every Jacobian from exact products, one per column, and need no
/// evaluations of g for it; the explicit method forms none.
#[test]
fn implicit_solvers_form_jacobians_from_exact_products() {
    let prepared = preset("hold").unwrap().prepare("test").unwrap();
    let case = prepared.case(Formulation::Paper, Drives::AsGiven).unwrap();
    let n = case.x0.len();
    let grid = OutputGrid {
        t_end: 0.5,
        dt_out: 0.01,
    };
    for method in [
        Method::Esdirk34,
        Method::Esdirk547,
        Method::Bdf,
        Method::Dop853,
    ] {
        let settings = SolverSettings {
            method,
            ..prepared.solver
        };
        let run = case
            .simulate(grid, &settings, &mut crate::simulation::unobserved)
            .unwrap();
        assert!(run.failure.is_none(), "{method:?}: {:?}", run.failure);
        let s = run.statistics;
        assert_eq!(s.jacobian_products, s.jacobians * n, "{method:?}: {s:?}");
        if method == Method::Dop853 {
            assert_eq!(s.jacobians, 0);
        } else {
            assert!(s.jacobians > 0, "{method:?}: {s:?}");
        }
    }
}
