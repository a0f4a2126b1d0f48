//! Modal analysis and convergence against independent facts: Rayleigh-Ritz bounds, the static
//! equilibrium, and the rigid limit EI -> infinity.

use crate::analysis::modal::{linearize, natural_modes, static_equilibrium};
use crate::analysis::statics::hold_preloads;
use crate::analysis::CylinderModel;
use crate::dynamics::DriveInputs;
use crate::dynamics::Workspace;
use crate::model::{Arm, Formulation, Model};
use crate::simulation::simulate;
use crate::study::preset;

fn frequencies(modes: &[crate::analysis::NaturalMode]) -> Vec<f64> {
    modes.iter().map(|m| m.frequency_hz.unwrap()).collect()
}

/// Rayleigh-Ritz: the sine modes of n booms span a subspace of those of n + 1, so at the same
/// state M and K of n modes are principal submatrices of those of n + 1 and, by Cauchy's
/// interlacing theorem, every natural frequency can only fall as modes are added.
#[test]
fn frequencies_converge_monotonically_from_above_as_modes_are_added() {
    for formulation in [Formulation::Full, Formulation::Paper] {
        let mut previous: Option<Vec<f64>> = None;
        for n in 1..=6 {
            let model = Model::compile(&Arm::seed(n, [7e3, 3.8e4]), formulation).unwrap();
            let mut z = vec![0.0; model.coordinates()];
            z[0] = 2.09;
            z[1] = 0.52;
            let lin = linearize(&model, &z, CylinderModel::Locked);
            let f = frequencies(&natural_modes(&lin, None).unwrap());
            if let Some(prev) = &previous {
                for (k, (now, before)) in f.iter().zip(prev).enumerate() {
                    // Equal up to the difference-quotient error of K (~1e-9 relative).
                    assert!(
                        *now <= before * (1.0 + 1e-9),
                        "{formulation}: f{} rose from {before} to {now} Hz at n = {n}",
                        k + 1
                    );
                }
            }
            previous = Some(f);
        }
    }
}

/// The static equilibrium leaves no generalized force, reproduces the rigid hold preloads for
/// the rigid model, and its modal coordinates solve K q = Q_q of the flexible model.
#[test]
fn static_equilibrium_balances_every_coordinate() {
    let arm = Arm::seed(2, [0.0, 0.0]);
    let pose = [2.09, 0.52];
    let (_, rigid) = static_equilibrium(&arm, Formulation::Rigid, &pose).unwrap();
    let hold = hold_preloads(&arm, &pose).unwrap();
    for (a, b) in rigid.preloads.iter().zip(&hold) {
        assert!((a - b).abs() < 1e-9 * b.abs(), "{a} vs {b}");
    }
    for formulation in [Formulation::Full, Formulation::Paper] {
        let (held, eq) = static_equilibrium(&arm, formulation, &pose).unwrap();
        let model = Model::compile(&held, formulation).unwrap();
        let mut ws = Workspace::new(&model);
        model.assemble(&eq.z, &[0.0; 6], DriveInputs::passive(), &mut ws);
        let residual = ws.force.amax();
        // Forces of ~4e4 N balance to 1e-10 of the gravity moment (~7e4 N m).
        assert!(residual < 1e-5, "{formulation}: residual {residual}");
        assert_eq!(&eq.z[..2], &pose);
        assert!(
            eq.z[2] > 1e-5,
            "{formulation}: boom 1 sags, q1_1 = {}",
            eq.z[2]
        );
    }
}

/// The seed's hold pose with the cylinders as the passive law is unstable in the rigid-body
/// directions (model.md: growth ~ e^(t / 1 s)); locked, it is stable.
#[test]
fn passive_hold_is_unstable_and_locked_hold_is_stable() {
    let arm = Arm::seed(2, [0.0, 0.0]);
    let (held, eq) = static_equilibrium(&arm, Formulation::Full, &[2.09, 0.52]).unwrap();
    let model = Model::compile(&held, Formulation::Full).unwrap();
    let linearization = linearize(&model, &eq.z, CylinderModel::Passive);
    // K = -df/dz is the Hessian of the potential (gravity, strain, cylinder laws), so it must be
    // symmetric; exact by automatic differentiation, it is so to rounding (measured 9e-18; the
    // former central differences gave 5e-15). A position-dependent force that
    // is not the gradient of a potential would show here.
    assert!(
        linearization.asymmetry < 1e-12,
        "asymmetry {:e}",
        linearization.asymmetry
    );
    let passive = natural_modes(&linearization, None).unwrap();
    let growth = passive[0].growth_rate.expect("an unstable direction");
    assert!((0.5..2.0).contains(&growth), "growth rate {growth} 1/s");
    let locked = natural_modes(&linearize(&model, &eq.z, CylinderModel::Locked), None).unwrap();
    assert!(locked.iter().all(|m| m.frequency_hz.is_some()));
    // The bending modes barely notice how the cylinders are modelled (< 3 %).
    for k in 2..6 {
        let (a, b) = (
            passive[k].frequency_hz.unwrap(),
            locked[k].frequency_hz.unwrap(),
        );
        assert!((a - b).abs() < 0.03 * b, "mode {}: {a} vs {b} Hz", k + 1);
    }
}

/// EI -> infinity: the flexible `collapse` converges to the rigid one. The deflection is
/// quasi-static, q ~ load / EI, so the platform deviation from the rigid path falls in
/// proportion to 1/EI: ten times stiffer booms, ten times smaller deviation.
#[test]
fn stiffer_booms_converge_to_the_rigid_trajectory_at_first_order() {
    let mut scenario = preset("collapse").unwrap();
    scenario.solver.rtol = 1e-9;
    scenario.solver.atol = 1e-12;
    scenario.time.dt_out = 1e-3;
    let base = scenario.prepare("collapse").unwrap();
    let rigid_model = Model::compile(&base.arm, Formulation::Rigid).unwrap();
    let rigid = simulate(
        &rigid_model,
        &base.initial_state(&rigid_model),
        base.grid,
        &base.solver,
        &mut crate::simulation::unobserved,
    )
    .unwrap();
    let rigid_py = rigid.results.platform.y.clone();
    let mut deviations = Vec::new();
    for factor in [1.0, 10.0, 100.0] {
        let mut arm = base.arm.clone();
        for b in &mut arm.booms {
            b.bending_stiffness *= factor;
        }
        let model = Model::compile(&arm, Formulation::Full).unwrap();
        let run = simulate(
            &model,
            &base.initial_state(&model),
            base.grid,
            &base.solver,
            &mut crate::simulation::unobserved,
        )
        .unwrap();
        assert!(run.failure.is_none());
        let py = &run.results.platform.y;
        let dev = py
            .iter()
            .zip(&rigid_py)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        println!("EI x {factor}: max |py - py_rigid| = {dev:.3e} m");
        deviations.push(dev);
    }
    for w in deviations.windows(2) {
        let ratio = w[0] / w[1];
        // First order: ratio 10 (measured 10.5); the dynamic response and the solver error
        // (~1e-9 m) shift it a little.
        assert!(
            (8.0..13.0).contains(&ratio),
            "deviation ratio {ratio} for ten times EI"
        );
    }
}

/// Regression: the natural frequencies of the `hold` pose that the README tabulates (paper
/// formulation, two modes per boom), locked and passive. Relative 1e-4: four digits as printed.
#[test]
fn hold_pose_frequencies_match_the_documented_table() {
    let arm = Arm::seed(2, [0.0, 0.0]);
    let (held, eq) = static_equilibrium(&arm, Formulation::Paper, &[2.09, 0.52]).unwrap();
    let model = Model::compile(&held, Formulation::Paper).unwrap();
    let locked = natural_modes(&linearize(&model, &eq.z, CylinderModel::Locked), None).unwrap();
    let documented = [1.6302, 3.6821, 74.3267, 80.2261, 256.8964, 296.7864];
    for (m, f) in locked.iter().zip(documented) {
        let got = m.frequency_hz.unwrap();
        assert!((got - f).abs() < 1e-4 * f, "locked: {got} vs {f} Hz");
    }
    let passive = natural_modes(&linearize(&model, &eq.z, CylinderModel::Passive), None).unwrap();
    for (m, g) in passive.iter().zip([1.0432, 0.2809]) {
        let got = m.growth_rate.unwrap();
        assert!(
            (got - g).abs() < 1e-3 * g,
            "passive growth {got} vs {g} 1/s"
        );
    }
    for (m, f) in passive[2..]
        .iter()
        .zip([73.6498, 78.8078, 256.2385, 296.0958])
    {
        let got = m.frequency_hz.unwrap();
        assert!((got - f).abs() < 1e-4 * f, "passive: {got} vs {f} Hz");
    }
}

/// A clamped-free boom's compiled modal block is the cantilever's: with the beam functions as
/// modes, the mass-matrix block of q (assembled from the quadrature points, no platform mass)
/// and the modal stiffness give omega_p = (beta_p l)^2 / l^2 sqrt(EI / rho), beta_p l the roots
/// of cos(beta l) cosh(beta l) = -1 (Blevins, table 8-1), to 1e-6 relative.
#[test]
fn a_clamped_free_boom_has_the_cantilever_frequencies() {
    use crate::model::ModeFamily;
    let mut arm = Arm::seed(5, [0.0, 0.0]);
    arm.booms.truncate(1);
    arm.cylinders.clear();
    arm.platform.mass = 0.0;
    arm.gravity = 0.0;
    arm.booms[0].mode_family = ModeFamily::ClampedFree;
    let b = arm.booms[0].clone();
    let model = Model::compile(&arm, Formulation::Full).unwrap();
    let nz = model.coordinates();
    let mut ws = Workspace::new(&model);
    let zero = vec![0.0; nz];
    model.assemble(&zero, &zero, DriveInputs::passive(), &mut ws);
    let m = ws.mass.view((1, 1), (5, 5)).clone_owned();
    let k = model.booms[0].stiffness_matrix.clone();
    // Generalized eigenvalues of (K, M) through the Cholesky factor of M.
    let l = m.clone().cholesky().unwrap().l();
    let li = l.clone().try_inverse().unwrap();
    let mut omega2: Vec<f64> = (li.clone() * k * li.transpose())
        .symmetric_eigen()
        .eigenvalues
        .iter()
        .copied()
        .collect();
    omega2.sort_by(f64::total_cmp);
    let rho = b.mass / b.length;
    let cantilever = [
        1.875104069,
        4.694091133,
        7.854757438,
        10.99554073,
        14.13716839,
    ];
    for (p, (w2, bl)) in omega2.iter().zip(cantilever).enumerate() {
        let exact = (bl / b.length).powi(2) * (b.bending_stiffness / rho).sqrt();
        let rel = (w2.sqrt() - exact).abs() / exact;
        assert!(rel < 1e-6, "mode {}: {} vs {exact} rad/s", p + 1, w2.sqrt());
    }
}
