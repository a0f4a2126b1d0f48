//! Whole runs against physics that must hold: energy conservation, rest, static deflection,
//! convergence in the tolerance.

use crate::model::{Formulation, Model};
use crate::simulation::Results;

/// One channel of the results.
type Channel = fn(&Results) -> &[f64];
use crate::dynamics::DriveInputs;
use crate::dynamics::Workspace;
use crate::simulation::{simulate, RunResult};
use crate::study::preset;
use crate::study::scenario::PreparedRun;

fn run(prepared: &PreparedRun, formulation: Formulation) -> (Model, RunResult) {
    let model = Model::compile(&prepared.arm, formulation).unwrap();
    let x0 = prepared.initial_state(&model);
    let result = simulate(
        &model,
        &x0,
        prepared.grid,
        &prepared.solver,
        &mut crate::simulation::unobserved,
    )
    .unwrap();
    assert!(result.failure.is_none(), "{:?}", result.failure);
    (model, result)
}

fn prepared(name: &str, rtol: f64, atol: f64) -> PreparedRun {
    let mut s = preset(name).unwrap();
    s.solver.rtol = rtol;
    s.solver.atol = atol;
    s.prepare(name).unwrap()
}

/// max |E - E0| / max K over the run, and max K (J).
fn energy_drift(model: &Model, result: &RunResult) -> (f64, f64) {
    let nz = model.coordinates();
    let mut ws = Workspace::new(model);
    let ts = &result.results;
    let energy: Vec<_> = (0..ts.len())
        .map(|i| {
            let x = ts.state(i);
            model.energy(&x[..nz], &x[nz..], &mut ws)
        })
        .collect();
    let e0 = energy[0].total();
    let scale = energy.iter().map(|e| e.kinetic).fold(0.0, f64::max);
    let drift = energy
        .iter()
        .map(|e| (e.total() - e0).abs())
        .fold(0.0, f64::max)
        / scale;
    (drift, scale)
}

/// The `free` arm (no cylinders, gravity) conserves the total energy of its own Lagrangian.
/// Drift is measured against the largest kinetic energy reached (the energy that changed form),
/// which is stricter than dividing by the total: the total depends on the height datum.
#[test]
fn free_arm_conserves_energy_to_1e_8_in_full_and_paper() {
    for formulation in [Formulation::Full, Formulation::Paper] {
        let p = prepared("free", 1e-11, 1e-13);
        let (model, result) = run(&p, formulation);
        let (drift, scale) = energy_drift(&model, &result);
        assert!(
            scale > 1e3,
            "the arm must actually fall: max kinetic energy {scale} J"
        );
        println!(
            "{formulation}: max |E - E0| / max K = {drift:.3e}, steps {}",
            result.statistics.steps
        );
        assert!(
            drift < 1e-8,
            "{formulation}: relative energy drift {drift:.3e}"
        );
    }
}

/// Every mode family, with and without correction modes, conserves the energy of the falling
/// arm in both flexible formulations: the seed's arm with force-free cylinders (no preload,
/// spring, damper or piston mass), which only place the correction modes' load points.
#[test]
fn every_mode_basis_conserves_the_energy_of_the_falling_arm() {
    use crate::model::{Arm, ModeFamily};
    let p = prepared("free", 1e-11, 1e-13);
    for family in ModeFamily::ALL {
        for corrections in [false, true] {
            let mut arm = Arm::seed(2, [0.0, 0.0]);
            for c in &mut arm.cylinders {
                c.law.stiffness = 0.0;
                c.law.damping = 0.0;
                c.law.piston_mass = 0.0;
            }
            for b in &mut arm.booms {
                b.mode_family = family;
                b.correction_modes = corrections;
            }
            for formulation in [Formulation::Full, Formulation::Paper] {
                let model = Model::compile(&arm, formulation).unwrap();
                let nz = model.coordinates();
                assert_eq!(nz > 6, corrections, "{family:?}: correction modes added");
                let mut x0 = vec![0.0; 2 * nz];
                x0[..2].copy_from_slice(&[2.09, 0.52]);
                let result = simulate(
                    &model,
                    &x0,
                    p.grid,
                    &p.solver,
                    &mut crate::simulation::unobserved,
                )
                .unwrap();
                assert!(result.failure.is_none(), "{:?}", result.failure);
                let (drift, scale) = energy_drift(&model, &result);
                println!("{family:?} corrections {corrections} {formulation}: drift {drift:.3e}");
                assert!(scale > 1e3, "the arm must fall");
                // The bound of the sine-only test above: rtol 1e-11 leaves ~1e-10.
                assert!(
                    drift < 1e-8,
                    "{family:?}, corrections {corrections}, {formulation}: drift {drift:.3e}"
                );
            }
        }
    }
}

/// The rigid arm held by the static cylinder forces stays where it is. The equilibrium is
/// unstable (model.md: growth ~ e^t), so the bound allows the round-off of the initial
/// residual (~1e-13 rad/s^2) to grow by e^5 ~ 150 and the solver error on top.
#[test]
fn rigid_hold_stays_at_rest() {
    let p = prepared("hold", 1e-8, 1e-11);
    let (_, result) = run(&p, Formulation::Rigid);
    let ts = &result.results;
    let b = &ts.booms;
    for (name, channel, start) in [
        ("theta1", &b[0].angle, 2.09),
        ("theta2", &b[1].angle, 0.52),
        ("dtheta1", &b[0].angular_velocity, 0.0),
        ("dtheta2", &b[1].angular_velocity, 0.0),
    ] {
        let dev = channel
            .iter()
            .map(|v| (v - start).abs())
            .fold(0.0, f64::max);
        println!("rigid hold: max |{name} - {start}| = {dev:.3e}");
        assert!(dev < 1e-9, "{name} moved by {dev:.3e}");
    }
    // The cylinders push with their hold forces throughout.
    for (j, f0) in p.arm.cylinders.iter().map(|c| c.law.preload).enumerate() {
        let f = &ts.cylinders[j].force;
        let dev = f.iter().map(|v| (v - f0).abs()).fold(0.0, f64::max);
        assert!(
            dev < 1e-6 * f0.abs(),
            "f{} strays by {dev} N from {f0} N",
            j + 1
        );
    }
}

/// Static deflection of the held flexible arm: with the angles at the pose and at rest,
/// K q_s = Q_q(theta_0, q = 0) (the modal equations of eq. 13 without the inertia terms). A step
/// load from q = 0 makes an undamped structure oscillate about q_s between about 0 and 2 q_s.
#[test]
fn flexible_hold_vibrates_about_the_static_deflection() {
    for formulation in [Formulation::Paper, Formulation::Full] {
        let p = prepared("hold", 1e-8, 1e-11);
        let (model, result) = run(&p, formulation);
        let nz = model.coordinates();
        let mut ws = Workspace::new(&model);
        let x0 = p.initial_state(&model);
        model.assemble(&x0[..nz], &x0[nz..], DriveInputs::passive(), &mut ws);
        let b = &model.booms[0];
        let k = &b.stiffness_matrix;
        let load = ws.force.rows(b.mode_offset, b.modes).clone_owned();
        let q_static = k.clone().lu().solve(&load).unwrap()[0];
        let q = &result.results.booms[0].modes[0].coordinate;
        // Mean over the first second, before the slow drift of the unstable pose matters.
        let first = &q[..=(1.0 / p.grid.dt_out).round() as usize];
        let mean = first.iter().sum::<f64>() / first.len() as f64;
        let max = first.iter().fold(f64::MIN, |a, b| a.max(*b));
        let min = first.iter().fold(f64::MAX, |a, b| a.min(*b));
        println!("{formulation}: q1_1 static {q_static:.4e}, mean {mean:.4e}, min {min:.4e}, max {max:.4e}");
        assert!(q_static.abs() > 1e-6, "the held arm must deflect");
        // Measured: mean within 0.2 % of q_s, peak within 0.1 % of 2 q_s, trough 0 (the start);
        // the bounds leave room for the beat with the other modes and the slow drift of the pose.
        assert!(
            (mean - q_static).abs() < 0.005 * q_static.abs(),
            "{formulation}: mean {mean} vs static {q_static}"
        );
        assert!(
            (max / q_static - 2.0).abs() < 0.01,
            "{formulation}: peak {max} vs 2 x static {q_static}"
        );
        assert!(
            min.abs() < 0.01 * q_static.abs(),
            "{formulation}: trough {min}"
        );
    }
}

/// Tolerance convergence: the hold case at rtol 1e-8 agrees with rtol 1e-10, for the stiff and
/// the explicit default method.
///
/// Measured (this test prints them), relative to each signal's size: bdf, positions ~1e-9,
/// q1_1 ~7e-6, dtheta2 ~1e-4; dop853, positions ~4e-11, q1_1 ~2e-7, dtheta2 ~2e-6. The
/// 79-296 Hz vibrations run through ~1500 periods in 5 s and the phase error of each step
/// accumulates, most for the vibrating signals. The bounds are ten times the measured values,
/// so that a regression in accuracy (not noise) fails the test.
#[test]
fn hold_at_rtol_1e_8_agrees_with_rtol_1e_10() {
    use crate::solve::Method;
    for (method, bounds) in [
        (Method::Bdf, [3e-8, 1e-4, 1e-3]),
        (Method::Dop853, [5e-10, 2e-6, 2e-5]),
    ] {
        let with = |rtol: f64, atol: f64| {
            let mut p = prepared("hold", rtol, atol);
            p.solver.method = method;
            run(&p, Formulation::Paper).1
        };
        let (loose, tight) = (with(1e-8, 1e-11), with(1e-10, 1e-13));
        assert_eq!(loose.method, method.name());
        let channels: [(&str, Channel); 5] = [
            ("theta2", |r| &r.booms[1].angle),
            ("px", |r| &r.platform.x),
            ("py", |r| &r.platform.y),
            ("q1_1", |r| &r.booms[0].modes[0].coordinate),
            ("dtheta2", |r| &r.booms[1].angular_velocity),
        ];
        for (name, channel) in channels {
            let (a, b) = (channel(&loose.results), channel(&tight.results));
            let diff = a
                .iter()
                .zip(b)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f64::max);
            let size = b.iter().map(|v| v.abs()).fold(0.0, f64::max);
            println!(
                "{}: {name}: max diff {diff:.3e}, max size {size:.3e}",
                method.name()
            );
            let bound = match name {
                "theta2" | "px" | "py" => bounds[0],
                "q1_1" => bounds[1],
                _ => bounds[2],
            };
            assert!(
                diff < bound * size,
                "{}: {name}: {diff:.3e} > {bound:e} x {size:.3e}",
                method.name()
            );
        }
    }
}

/// The drawn arm is the simulated one: the tip of the last centre line is the platform position
/// the run recorded (from the platform's own kinematics), and the distance between each
/// cylinder's drawn ends is the length it recorded, at every sample of a vibrating `hold` run.
#[test]
fn arm_pose_tip_is_the_recorded_platform_and_cylinder_ends_the_recorded_lengths() {
    use crate::simulation::ArmPose;
    let mut s = preset("hold").unwrap();
    s.formulation = Formulation::Full;
    s.time.t_end = 0.05;
    let p = s.prepare("hold").unwrap();
    let (model, result) = run(&p, Formulation::Full);
    let r = &result.results;
    assert!(
        r.max_first_mode() > 1e-7,
        "the booms must vibrate for this test"
    );
    for i in 0..r.len() {
        let pose = ArmPose::new(&model, &r.z(i), 17);
        let (px, py) = (r.platform.x[i], r.platform.y[i]);
        assert!(
            (pose.platform[0] - px).abs() < 1e-12 && (pose.platform[1] - py).abs() < 1e-12,
            "sample {i}: drawn tip {:?}, recorded platform ({px}, {py})",
            pose.platform
        );
        for (j, [a, b]) in pose.cylinders.iter().enumerate() {
            let drawn = (b[0] - a[0]).hypot(b[1] - a[1]);
            let recorded = r.cylinders[j].length[i];
            assert!(
                (drawn - recorded).abs() < 1e-12,
                "sample {i}, cylinder {}: drawn {drawn} m, recorded {recorded} m",
                j + 1
            );
        }
    }
}

/// With the modal coordinates zeroed each boom is a straight chord of its length from the tip
/// of the boom below; the deflected pose differs from it by q_11 sin(pi x / l_1) along n_1.
#[test]
fn rigid_arm_pose_is_straight_chords_and_the_deflection_is_the_mode_along_the_normal() {
    use crate::model::Arm;
    use crate::simulation::ArmPose;
    let model = Model::compile(&Arm::seed(2, [0.0, 0.0]), Formulation::Full).unwrap();
    let (th1, th2, q11) = (2.09, 0.52, 0.01);
    let z = [th1, th2, q11, 0.0, 0.003, -0.002];
    let rigid = ArmPose::rigid(&model, &z, 9);
    let mut root = [0.0, 0.0];
    for (k, (points, theta)) in rigid.booms.iter().zip([th1, th2]).enumerate() {
        let length = model.booms[k].length;
        let (s, c) = f64::sin_cos(theta);
        for (i, p) in points.iter().enumerate() {
            let x = length * i as f64 / 8.0;
            assert!(
                (p[0] - root[0] - x * c).abs() < 1e-12,
                "boom {k}, point {i}"
            );
            assert!(
                (p[1] - root[1] - x * s).abs() < 1e-12,
                "boom {k}, point {i}"
            );
        }
        root = *points.last().unwrap();
    }
    assert_eq!(rigid.platform, root);
    let flexible = ArmPose::new(&model, &z, 9);
    let (mid_f, mid_r) = (flexible.booms[0][4], rigid.booms[0][4]);
    let n1 = [-th1.sin(), th1.cos()];
    assert!((mid_f[0] - mid_r[0] - q11 * n1[0]).abs() < 1e-12);
    assert!((mid_f[1] - mid_r[1] - q11 * n1[1]).abs() < 1e-12);
    // Sine modes leave the tips where the chords put them.
    for k in 0..2 {
        let (tf, tr) = (flexible.booms[k][8], rigid.booms[k][8]);
        assert!((tf[0] - tr[0]).abs() < 1e-12 && (tf[1] - tr[1]).abs() < 1e-12);
    }
    assert_eq!(flexible.points().len(), 2 * 9 + 2 * 2 + 1);
}

/// Two runs of `hold` in lock step, the arms differing in their data (platform 80 and 290 kg,
/// other poses, one run longer), give each run's own results to the bit: every channel of
/// every sample, the statistics. Both programs share one structure, so most evaluations of the
/// shorter run go through the pair's two-lane machine code with constants per lane.
#[test]
fn two_runs_in_lock_step_give_each_its_own_results() {
    use crate::simulation::{simulate_driven, simulate_driven_pair, PAIRED_EVALUATIONS};
    let set_up = |mass: f64, theta: f64, t_end: f64| {
        let mut scenario = preset("hold").unwrap();
        scenario.platform.mass = mass;
        scenario.initial.theta[0] = theta;
        scenario.time.t_end = t_end;
        let p = scenario.prepare("test").unwrap();
        let case = p
            .case(p.formulation, crate::study::case::Drives::AsGiven)
            .unwrap();
        (p, case)
    };
    let runs = [set_up(80.0, 2.0, 1.5), set_up(290.0, 2.15, 2.0)];
    let alone: Vec<RunResult> = runs
        .iter()
        .map(|(p, c)| {
            simulate_driven(
                &c.model,
                c.actuation.clone(),
                &c.x0,
                p.grid,
                &p.solver,
                &mut crate::simulation::unobserved,
            )
            .unwrap()
        })
        .collect();
    let before = PAIRED_EVALUATIONS.with(|n| n.get());
    let [(pa, ca), (pb, cb)] = &runs;
    let together = simulate_driven_pair([
        (&ca.model, ca.actuation.clone(), &ca.x0, pa.grid, &pa.solver),
        (&cb.model, cb.actuation.clone(), &cb.x0, pb.grid, &pb.solver),
    ])
    .map(|r| r.unwrap());
    let paired = PAIRED_EVALUATIONS.with(|n| n.get()) - before;
    for (l, (a, t)) in alone.iter().zip(&together).enumerate() {
        assert_eq!(a.statistics, t.statistics, "run {l}");
        assert_eq!(a.failure, t.failure, "run {l}");
        assert_eq!(a.results.len(), t.results.len(), "run {l}");
        for (x, y) in a.results.columns().iter().zip(t.results.columns()) {
            assert!(
                x.values.len() == y.values.len()
                    && x.values
                        .iter()
                        .zip(y.values)
                        .all(|(x, y)| x.to_bits() == y.to_bits()),
                "run {l}: {}",
                x.name
            );
        }
    }
    let shorter = alone[0].statistics.rhs_evaluations;
    assert!(
        paired > shorter / 2,
        "{paired} of {shorter} evaluations in pairs"
    );
}
