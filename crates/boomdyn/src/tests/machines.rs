//! Machines beyond the seed arm: point masses with rotary inertia, massless rigid links, free
//! joints with rotational springs and dampers, against independent references (analytic
//! pendulum periods, finite differences of the kinetic energy written out here, the Lagrange
//! equations, energy conservation).

use super::common::uniform;
use super::equations::assert_lagrange;
use crate::dynamics::{DriveInputs, Workspace};
use crate::model::{Arm, Boom, Formulation, JointLaw, ModeFamily, Model, ModelError, PointMass};
use crate::simulation::{simulate, unobserved};
use crate::solve::{OutputGrid, SolverSettings};
use std::f64::consts::PI;

fn boom(length: f64, mass: f64, modes: usize) -> Boom {
    Boom {
        length,
        mass,
        bending_stiffness: 2e7,
        modes,
        mode_family: ModeFamily::PinnedPinnedSine,
        damping_ratio: 0.0,
        correction_modes: false,
        section: None,
    }
}

/// Two elastic booms with no cylinders, a point mass with inertia on each, the platform, and
/// springs at both joints.
fn two_link_machine(modes: usize) -> Arm {
    let mut arm = Arm::seed(modes, [0.0, 0.0]);
    arm.cylinders.clear();
    // Soft booms, so that the strain forces do not swamp the inertia terms under test.
    for b in &mut arm.booms {
        b.bending_stiffness = 2e5;
    }
    arm.point_masses = vec![
        PointMass {
            boom: 0,
            abscissa: 2.7,
            mass: 180.0,
            inertia: 350.0,
        },
        PointMass {
            boom: 1,
            abscissa: 6.1,
            mass: 90.0,
            inertia: 120.0,
        },
    ];
    arm.joints = vec![
        JointLaw {
            joint: 0,
            stiffness: 4e4,
            damping: 0.0,
            reference_angle: 1.9,
        },
        JointLaw {
            joint: 1,
            stiffness: 1.5e4,
            damping: 0.0,
            reference_angle: -1.4,
        },
    ];
    arm
}

/// Chord-frame kinematics written out for the test (not the model's): the position of the point
/// at `x` on boom `k` and the tangent angle psi = theta_k + atan(v_k'(x)) there.
fn written_out(model: &Model, z: &[f64], k: usize, x: f64) -> ([f64; 2], f64) {
    let nb = model.arm.booms.len();
    let offset = |j: usize| nb + model.arm.booms[..j].iter().map(|b| b.modes).sum::<usize>();
    let deflection = |j: usize, x: f64| -> (f64, f64) {
        (0..model.arm.booms[j].modes)
            .map(|p| {
                let m = model.mode_shape(j, p, x);
                (m.value * z[offset(j) + p], m.slope * z[offset(j) + p])
            })
            .fold((0.0, 0.0), |a, b| (a.0 + b.0, a.1 + b.1))
    };
    let mut r = [0.0; 2];
    for j in 0..=k {
        let (a, (v, _)) = if j < k {
            let l = model.arm.booms[j].length;
            (l, deflection(j, l))
        } else {
            (x, deflection(j, x))
        };
        let (s, c) = z[j].sin_cos();
        r[0] += a * c - v * s;
        r[1] += a * s + v * c;
    }
    (r, z[k] + deflection(k, x).1.atan())
}

/// The point masses' part of M (the model with them minus the model without) is the Hessian in
/// z' of their kinetic energy 1/2 m |R'|^2 + 1/2 J psi'^2, with R' and psi' by central
/// differences of the written-out kinematics along z'. In `full` at a deflected state; in
/// `paper` at q = 0, where its frozen kinematics are exact.
#[test]
fn point_mass_mass_matrix_is_the_hessian_of_their_kinetic_energy() {
    let mut rnd = uniform(0x5eed_0016);
    for formulation in [Formulation::Full, Formulation::Paper] {
        let arm = two_link_machine(3);
        let mut bare = arm.clone();
        bare.point_masses.clear();
        let with = Model::compile(&arm, formulation).unwrap();
        let without = Model::compile(&bare, formulation).unwrap();
        let nz = with.coordinates();
        let mut z: Vec<f64> = vec![2.09 + 0.2 * rnd(), 0.52 + 0.2 * rnd()];
        let deflected = formulation == Formulation::Full;
        z.extend((2..nz).map(|_| if deflected { 0.05 * rnd() } else { 0.0 }));
        let mut ws = Workspace::new(&with);
        let m =
            with.mass_matrix(&z, &mut ws) - without.mass_matrix(&z, &mut Workspace::new(&without));
        let kinetic = |v: &[f64]| -> f64 {
            let h = 1e-6;
            let zp: Vec<f64> = z.iter().zip(v).map(|(a, d)| a + h * d).collect();
            let zm: Vec<f64> = z.iter().zip(v).map(|(a, d)| a - h * d).collect();
            arm.point_masses
                .iter()
                .map(|pm| {
                    let (rp, pp) = written_out(&with, &zp, pm.boom, pm.abscissa);
                    let (rm, ppm) = written_out(&with, &zm, pm.boom, pm.abscissa);
                    let v = [(rp[0] - rm[0]) / (2.0 * h), (rp[1] - rm[1]) / (2.0 * h)];
                    let w = (pp - ppm) / (2.0 * h);
                    0.5 * pm.mass * (v[0] * v[0] + v[1] * v[1]) + 0.5 * pm.inertia * w * w
                })
                .sum()
        };
        let e = |i: usize| {
            let mut v = vec![0.0; nz];
            v[i] = 1.0;
            v
        };
        let scale = m.amax();
        assert!(scale > 1e3, "the point masses must matter: {scale}");
        for i in 0..nz {
            for j in 0..nz {
                let expected = if i == j {
                    2.0 * kinetic(&e(i))
                } else {
                    let mut both = e(i);
                    both[j] = 1.0;
                    kinetic(&both) - kinetic(&e(i)) - kinetic(&e(j))
                };
                // Central differences with h = 1e-6 of positions of ~10 m: ~1e-9 m/s of
                // rounding in each velocity, so ~1e-6 of the largest entry (~1e4 kg m^2).
                assert!(
                    (m[(i, j)] - expected).abs() < 1e-6 * scale,
                    "{formulation}: M[{i},{j}] = {} vs {expected}",
                    m[(i, j)]
                );
            }
        }
    }
}

/// f is the Lagrange equation of M and of the potential with the joint springs' energy
/// 1/2 k (r - r0)^2: velocity terms of the rotary inertias and the spring moments through the
/// exact relative rotation, in every formulation.
#[test]
fn point_masses_and_joint_springs_satisfy_the_lagrange_equations() {
    let mut rnd = uniform(0xa11_0016);
    for formulation in [Formulation::Full, Formulation::Paper, Formulation::Rigid] {
        let model = Model::compile(&two_link_machine(2), formulation).unwrap();
        let nz = model.coordinates();
        for _ in 0..3 {
            let mut z = vec![2.09 + 0.3 * rnd(), 0.52 + 0.3 * rnd()];
            z.extend((2..nz).map(|_| 0.04 * rnd()));
            let zd: Vec<f64> = (0..nz)
                .map(|i| if i < 2 { 0.8 } else { 0.5 } * rnd())
                .collect();
            assert_lagrange(&model, &z, &zd);
        }
    }
}

/// The solver settings of the integrations here: tolerances far below what the tests compare
/// (periods to 1e-6, energies to 1e-7 relative).
fn tight() -> SolverSettings {
    SolverSettings {
        rtol: 1e-11,
        atol: 1e-13,
        ..SolverSettings::default()
    }
}

/// Small-amplitude period of the pendulum `arm` (one rigid link, no cylinder) hanging at
/// theta = -pi/2, from upward crossings of the equilibrium over four periods.
fn measured_period(arm: &Arm, amplitude: f64) -> f64 {
    let model = Model::compile(arm, Formulation::Rigid).unwrap();
    let settings = tight();
    let grid = OutputGrid {
        t_end: 16.0,
        dt_out: 1e-4,
    };
    let x0 = [-PI / 2.0 + amplitude, 0.0];
    let result = simulate(&model, &x0, grid, &settings, &mut unobserved).unwrap();
    assert!(result.failure.is_none(), "{:?}", result.failure);
    let (t, th) = (&result.results.time, &result.results.booms[0].angle);
    let crossings: Vec<f64> = (1..t.len())
        .filter(|&i| th[i - 1] < -PI / 2.0 && th[i] >= -PI / 2.0)
        .map(|i| {
            let (a, b) = (th[i - 1] + PI / 2.0, th[i] + PI / 2.0);
            t[i - 1] - a * (t[i] - t[i - 1]) / (b - a)
        })
        .collect();
    assert!(crossings.len() >= 5, "{} crossings", crossings.len());
    (crossings[4] - crossings[0]) / 4.0
}

fn pendulum(link_mass: f64, point: PointMass, joint: Option<JointLaw>) -> Arm {
    let mut arm = Arm::seed(0, [0.0, 0.0]);
    arm.booms = vec![boom(2.0, link_mass, 0)];
    arm.cylinders.clear();
    arm.platform.mass = 0.0;
    arm.point_masses = vec![point];
    arm.joints = joint.into_iter().collect();
    arm
}

/// A compound pendulum (uniform rigid link of 2 m and 12 kg, a point mass of 30 kg with 0.8
/// kg m^2 at 1.5 m, free pin) swings with T = 2 pi sqrt(I_O / (m_tot g d)); with a rotational
/// spring k at the pin, T = 2 pi sqrt(I_O / (m_tot g d + k)). The amplitude of 2e-3 rad
/// lengthens the period by theta0^2 / 16 = 2.5e-7 (and less with the spring), the interpolated
/// crossings are exact to ~1e-9 s: a tolerance of 1e-6 relative.
#[test]
fn compound_pendulum_period_matches_the_analytic_one() {
    let (l, ml, mp, a, j, g) = (2.0, 12.0, 30.0, 1.5, 0.8, 9.81);
    let point = PointMass {
        boom: 0,
        abscissa: a,
        mass: mp,
        inertia: j,
    };
    let io = ml * l * l / 3.0 + mp * a * a + j;
    let gravity_stiffness = g * (ml * l / 2.0 + mp * a);
    for k in [0.0, 900.0] {
        let joint = (k > 0.0).then_some(JointLaw {
            joint: 0,
            stiffness: k,
            damping: 0.0,
            reference_angle: -PI / 2.0,
        });
        let measured = measured_period(&pendulum(ml, point, joint), 2e-3);
        let expected = 2.0 * PI * (io / (gravity_stiffness + k)).sqrt();
        println!("k = {k}: T = {measured:.9} s, analytic {expected:.9} s");
        assert!(
            (measured / expected - 1.0).abs() < 1e-6,
            "k = {k}: T = {measured} s vs {expected} s"
        );
    }
}

/// A massless rigid link with a point mass at its end is the simple pendulum T = 2 pi sqrt(l/g).
#[test]
fn massless_link_with_a_point_mass_is_the_simple_pendulum() {
    let point = PointMass {
        boom: 0,
        abscissa: 2.0,
        mass: 5.0,
        inertia: 0.0,
    };
    let measured = measured_period(&pendulum(0.0, point, None), 2e-3);
    let expected = 2.0 * PI * (2.0 / 9.81_f64).sqrt();
    assert!(
        (measured / expected - 1.0).abs() < 1e-6,
        "T = {measured} s vs {expected} s"
    );
}

/// A massless link with nothing to move is refused, naming the link's mass; so is a massless
/// elastic boom, and a point mass off its boom.
#[test]
fn singular_massless_links_are_refused_by_name() {
    let mut arm = Arm::seed(0, [0.0, 0.0]);
    arm.booms[1].mass = 0.0;
    arm.platform.mass = 0.0;
    arm.cylinders.clear();
    let e = Model::compile(&arm, Formulation::Rigid).unwrap_err();
    let text = e.to_string();
    assert!(text.starts_with("booms[2].mass: "), "{text}");
    assert!(text.contains("singular"), "{text}");
    // The same link with a point mass beyond its joint is fine.
    arm.point_masses.push(PointMass {
        boom: 1,
        abscissa: 3.0,
        mass: 40.0,
        inertia: 0.0,
    });
    Model::compile(&arm, Formulation::Rigid).unwrap();
    // Elastic booms need mass.
    let mut elastic = Arm::seed(2, [0.0, 0.0]);
    elastic.booms[0].mass = 0.0;
    let e = Model::compile(&elastic, Formulation::Full).unwrap_err();
    assert!(
        matches!(&e, ModelError::OutOfRange { field, .. } if field == "booms[1].mass"),
        "{e}"
    );
    arm.point_masses[0].abscissa = 9.0;
    let e = Model::compile(&arm, Formulation::Rigid).unwrap_err();
    assert!(e.to_string().starts_with("point_masses[1].at = 9 m"), "{e}");
}

/// A free-jointed double pendulum of elastic booms with point masses, rotary inertias and joint
/// springs (no damping anywhere) conserves the energy of its Lagrangian in `full` and `paper`.
/// Drift is measured against the largest kinetic energy; 1e-7 is ~100 times the drift of a
/// tolerance of 1e-11 over this run.
#[test]
fn free_jointed_double_pendulum_conserves_energy() {
    for formulation in [Formulation::Full, Formulation::Paper] {
        let model = Model::compile(&two_link_machine(2), formulation).unwrap();
        let nz = model.coordinates();
        let mut x0 = vec![0.0; 2 * nz];
        x0[0] = 1.2;
        x0[1] = -0.3;
        let settings = tight();
        let grid = OutputGrid {
            t_end: 2.0,
            dt_out: 1e-2,
        };
        let result = simulate(&model, &x0, grid, &settings, &mut unobserved).unwrap();
        assert!(result.failure.is_none(), "{:?}", result.failure);
        let mut ws = Workspace::new(&model);
        let energy: Vec<_> = (0..result.results.len())
            .map(|i| {
                let x = result.results.state(i);
                model.energy(&x[..nz], &x[nz..], &mut ws)
            })
            .collect();
        let kmax = energy.iter().map(|e| e.kinetic).fold(0.0, f64::max);
        assert!(kmax > 1e3, "{formulation}: it must swing: {kmax} J");
        let jmax = energy.iter().map(|e| e.joints).fold(0.0, f64::max);
        assert!(jmax > 1e2, "{formulation}: the springs must work: {jmax} J");
        let drift = energy
            .iter()
            .map(|e| (e.total() - energy[0].total()).abs())
            .fold(0.0, f64::max)
            / kmax;
        println!("{formulation}: drift {drift:.2e} of max K {kmax:.1} J");
        assert!(drift < 1e-7, "{formulation}: drift {drift:.3e}");
    }
}

/// A joint damper dissipates: with damping, the energy falls monotonically (to the solver's
/// rounding) and by a clear amount.
#[test]
fn joint_dampers_dissipate() {
    let mut arm = two_link_machine(0);
    for j in &mut arm.joints {
        j.damping = 800.0;
    }
    let model = Model::compile(&arm, Formulation::Rigid).unwrap();
    let x0 = [1.2, -0.3, 0.0, 0.0];
    let grid = OutputGrid {
        t_end: 3.0,
        dt_out: 1e-2,
    };
    let settings = SolverSettings {
        rtol: 1e-10,
        atol: 1e-12,
        ..SolverSettings::default()
    };
    let result = simulate(&model, &x0, grid, &settings, &mut unobserved).unwrap();
    let mut ws = Workspace::new(&model);
    let e: Vec<f64> = (0..result.results.len())
        .map(|i| {
            let x = result.results.state(i);
            model.energy(&x[..2], &x[2..], &mut ws).total()
        })
        .collect();
    let scale = e[0].abs().max(1.0);
    assert!(e.windows(2).all(|w| w[1] <= w[0] + 1e-8 * scale));
    assert!(
        e[0] - e[e.len() - 1] > 1e3,
        "{} J lost",
        e[0] - e[e.len() - 1]
    );
    // And the accelerations at rest in the spring's relaxed pose with no gravity are zero.
    let mut flat = arm.clone();
    flat.gravity = 0.0;
    flat.joints[0].reference_angle = 0.4;
    flat.joints[1].reference_angle = 0.3;
    let model = Model::compile(&flat, Formulation::Rigid).unwrap();
    let mut ws = Workspace::new(&model);
    let mut out = [1.0; 2];
    model
        .accelerations(
            &[0.4, 0.7],
            &[0.0, 0.0],
            DriveInputs::passive(),
            &mut ws,
            &mut out,
        )
        .unwrap();
    assert!(out.iter().all(|a| a.abs() < 1e-12), "{out:?}");
}
