//! The equations of motion against independent references: the seed's printed matrices
//! (eq. 13), finite differences of the Lagrangian, and finite differences of the cylinder lengths.

use super::common::uniform;
use crate::dynamics::DriveInputs;
use crate::dynamics::Workspace;
use crate::model::{Arm, Formulation, Model};
use nalgebra::DMatrix;
use std::f64::consts::PI;

/// A few poses and deflected states (angles in rad, modal coordinates in m).
fn states(nz: usize) -> Vec<(Vec<f64>, Vec<f64>)> {
    let mut out = Vec::new();
    let mut rnd = uniform(0x2545f4914f6cdd1d);
    for _ in 0..4 {
        let mut z = vec![2.09 + 0.5 * rnd(), 0.52 + 0.5 * rnd()];
        let mut zd = vec![0.8 * rnd(), 0.8 * rnd()];
        for _ in 2..nz {
            z.push(0.02 * rnd());
            zd.push(0.5 * rnd());
        }
        out.push((z, zd));
    }
    out
}

fn arm_without_cylinders(modes: usize) -> Arm {
    let mut arm = Arm::seed(modes, [0.0, 0.0]);
    arm.cylinders.clear();
    arm
}

#[test]
fn paper_mass_matrix_equals_printed_g_h_m_blocks() {
    let arm = arm_without_cylinders(2);
    let model = Model::compile(&arm, Formulation::Paper).unwrap();
    let mut ws = Workspace::new(&model);
    let (l1, l2, m1, m2, m) = (7.5, 8.5, 650.0, 550.0, 150.0);
    for (z, _) in states(6) {
        let mm = model.mass_matrix(&z, &mut ws);
        let c = (z[0] - z[1]).cos();
        let g = [
            [(m1 / 3.0 + m2 + m) * l1 * l1, (m2 / 2.0 + m) * l1 * l2 * c],
            [(m2 / 2.0 + m) * l1 * l2 * c, (m2 / 3.0 + m) * l2 * l2],
        ];
        let h = [
            [
                m1 * l1 / PI,
                -0.5 * m1 * l1 / PI,
                2.0 * m2 * l1 / PI * c,
                0.0,
            ],
            [0.0, 0.0, m2 * l2 / PI, -0.5 * m2 * l2 / PI],
        ];
        let mq = [m1 / 2.0, m1 / 2.0, m2 / 2.0, m2 / 2.0];
        let mut printed = DMatrix::<f64>::zeros(6, 6);
        for i in 0..2 {
            for j in 0..2 {
                printed[(i, j)] = g[i][j];
            }
            for j in 0..4 {
                printed[(i, 2 + j)] = h[i][j];
                printed[(2 + j, i)] = h[i][j];
            }
        }
        for j in 0..4 {
            printed[(2 + j, 2 + j)] = mq[j];
        }
        for i in 0..6 {
            for j in 0..6 {
                // Quadrature is exact up to rounding: relative 1e-12 of the largest entry.
                let tol = 1e-12 * printed[(0, 0)];
                assert!(
                    (mm[(i, j)] - printed[(i, j)]).abs() < tol,
                    "M[{i}][{j}] = {} vs printed {} at z = {z:?}",
                    mm[(i, j)],
                    printed[(i, j)]
                );
            }
        }
    }
}

#[test]
fn modal_stiffness_equals_printed_n() {
    let model = Model::compile(&arm_without_cylinders(2), Formulation::Paper).unwrap();
    let printed = [
        6e8 * PI.powi(4) / (2.0 * 7.5f64.powi(3)),
        8.0 * 6e8 * PI.powi(4) / 7.5f64.powi(3),
        5e8 * PI.powi(4) / (2.0 * 8.5f64.powi(3)),
        8.0 * 5e8 * PI.powi(4) / 8.5f64.powi(3),
    ];
    let k = [
        &model.booms[0].stiffness_matrix,
        &model.booms[1].stiffness_matrix,
    ];
    for (i, expected) in printed.iter().enumerate() {
        let got = k[i / 2][(i % 2, i % 2)];
        assert!(
            (got - expected).abs() < 1e-12 * expected,
            "N[{i}] = {got} vs {expected}"
        );
        let off = k[i / 2][(i % 2, 1 - i % 2)];
        assert!(off.abs() < 1e-12 * expected, "off-diagonal {off}");
    }
}

#[test]
fn mass_matrix_is_positive_definite() {
    for formulation in [Formulation::Full, Formulation::Paper, Formulation::Rigid] {
        for modes in [0, 1, 2, 5] {
            let model = Model::compile(&Arm::seed(modes, [1e4, 1e4]), formulation).unwrap();
            let mut ws = Workspace::new(&model);
            for (z, _) in states(model.coordinates()) {
                // Symmetric by construction (the assembly mirrors its upper triangle); what can
                // fail is positive definiteness.
                let m = model.mass_matrix(&z, &mut ws);
                let eig = m.symmetric_eigenvalues();
                let min = eig.min();
                assert!(
                    min > 0.0,
                    "{formulation}, n = {modes}: smallest eigenvalue {min}"
                );
            }
        }
    }
}

/// Central difference of a scalar function along `dir`; step h balances truncation (~h^2) and
/// rounding (~1e-16 |f| / h).
fn directional(f: &dyn Fn(&[f64]) -> f64, z: &[f64], dir: &[f64], h: f64) -> f64 {
    let zp: Vec<f64> = z.iter().zip(dir).map(|(a, d)| a + h * d).collect();
    let zm: Vec<f64> = z.iter().zip(dir).map(|(a, d)| a - h * d).collect();
    (f(&zp) - f(&zm)) / (2.0 * h)
}

fn unit(n: usize, i: usize) -> Vec<f64> {
    let mut e = vec![0.0; n];
    e[i] = 1.0;
    e
}

#[test]
fn cylinder_jacobian_matches_finite_differences_of_length() {
    for formulation in [Formulation::Full, Formulation::Paper, Formulation::Rigid] {
        let model = Model::compile(&Arm::seed(3, [1e4, 1e4]), formulation).unwrap();
        let nz = model.coordinates();
        let ws = std::cell::RefCell::new(Workspace::new(&model));
        for (z, zd) in states(nz) {
            let states = model.cylinder_states(&z, &zd, &mut ws.borrow_mut());
            for (c, s) in states.iter().enumerate() {
                let y = |z: &[f64]| model.cylinder_states(z, &zd, &mut ws.borrow_mut())[c].length;
                for i in 0..nz {
                    let fd = directional(&y, &z, &unit(nz, i), 1e-6);
                    // Truncation h^2 |y'''| ~ 1e-12 * 10 m; rounding 1e-16 * 10 m / 1e-6.
                    assert!(
                        (s.jacobian[i] - fd).abs() < 1e-8,
                        "{formulation}: J[{c}][{i}] = {} vs {fd}",
                        s.jacobian[i]
                    );
                }
                // The rate is J z' and the bias acceleration is (d/dt J) z'.
                let rate: f64 = s.jacobian.iter().zip(&zd).map(|(j, v)| j * v).sum();
                assert!((s.rate - rate).abs() < 1e-12);
                let ydot = |z: &[f64]| model.cylinder_states(z, &zd, &mut ws.borrow_mut())[c].rate;
                let bias = directional(&ydot, &z, &zd, 1e-6);
                assert!(
                    (s.bias_acceleration - bias).abs() < 1e-7,
                    "{formulation}: J' z' = {} vs {bias}",
                    s.bias_acceleration
                );
            }
        }
    }
}

/// Check f(z, z') against the Lagrange equations of T = 1/2 z'^T M z' and of the potential
/// V = E_gravity + E_strain + E_cylinders + E_joints (dampers off):
///   f = -dV/dz - (M' z' - 1/2 d(z'^T M z')/dz),
/// with the right side formed by central differences of the mass matrix and of the energy.
pub(super) fn assert_lagrange(model: &Model, z: &[f64], zd: &[f64]) {
    let nz = model.coordinates();
    let formulation = model.formulation;
    let ws = std::cell::RefCell::new(Workspace::new(model));
    model.assemble(z, zd, DriveInputs::passive(), &mut ws.borrow_mut());
    let f = ws.borrow().force.clone();
    let zero = vec![0.0; nz];
    let potential = |z: &[f64]| {
        let e = model.energy(z, &zero, &mut ws.borrow_mut());
        e.gravity + e.strain + e.cylinders + e.joints
    };
    let kinetic_metric = |z: &[f64]| {
        let m = model.mass_matrix(z, &mut ws.borrow_mut());
        (0..nz)
            .map(|i| (0..nz).map(|j| zd[i] * m[(i, j)] * zd[j]).sum::<f64>())
            .sum::<f64>()
    };
    let h = 1e-6;
    let zp: Vec<f64> = z.iter().zip(zd).map(|(a, d)| a + h * d).collect();
    let zm: Vec<f64> = z.iter().zip(zd).map(|(a, d)| a - h * d).collect();
    let m_plus = model.mass_matrix(&zp, &mut ws.borrow_mut());
    let m_minus = model.mass_matrix(&zm, &mut ws.borrow_mut());
    let mdot_zd = (m_plus - m_minus) / (2.0 * h) * nalgebra::DVector::from_column_slice(zd);
    let scale = f.amax().max(1.0);
    for i in 0..nz {
        let dv = directional(&potential, z, &unit(nz, i), h);
        let dt = directional(&kinetic_metric, z, &unit(nz, i), h);
        let expected = -dv - (mdot_zd[i] - 0.5 * dt);
        // Central differences of quantities of size ~1e6 with h = 1e-6: ~1e-4 absolute from
        // rounding, a relative 1e-8 of the largest force.
        assert!(
            (f[i] - expected).abs() < 1e-8 * scale + 1e-3,
            "{formulation}: f[{i}] = {} vs Lagrange {expected}",
            f[i]
        );
    }
}

/// The right-hand side f must be the Lagrange equations of T = 1/2 z'^T M z' and of the
/// potential V = E_gravity + E_strain + E_cylinders (dampers off):
///   f(z, z') = -dV/dz - (M' z' - 1/2 d(z'^T M z')/dz).
/// Both sides are computed independently: f by the assembly, the right side by finite
/// differences of the mass matrix and of the energy.
#[test]
fn right_hand_side_is_the_lagrange_equation_of_mass_matrix_and_potential() {
    for formulation in [Formulation::Full, Formulation::Paper, Formulation::Rigid] {
        let mut arm = Arm::seed(2, [2e4, 1.5e4]);
        for c in &mut arm.cylinders {
            c.law.damping = 0.0;
            c.law.stiffness = 5e3;
        }
        let model = Model::compile(&arm, formulation).unwrap();
        for (z, zd) in states(model.coordinates()) {
            assert_lagrange(&model, &z, &zd);
        }
    }
}

/// A three-boom arm with different mode counts per boom (2, 3, 1) and a third cylinder from
/// boom 2 to boom 3: nothing in the assembly is written for two booms.
fn three_boom_arm() -> Arm {
    use crate::model::{Attachment, Boom, Cylinder, ModeFamily};
    let mut arm = Arm::seed(2, [2e4, 1.5e4]);
    arm.booms[1].modes = 3;
    arm.booms.push(Boom {
        length: 5.0,
        mass: 300.0,
        bending_stiffness: 2e8,
        modes: 1,
        mode_family: ModeFamily::PinnedPinnedSine,
        damping_ratio: 0.0,
        correction_modes: false,
        section: None,
    });
    let mut third = arm.cylinders[1].clone();
    third.base = Attachment::Boom {
        boom: 1,
        abscissa: 7.0,
    };
    third.rod = Attachment::Boom {
        boom: 2,
        abscissa: 0.8,
    };
    third.law.free_length = 2.0;
    arm.cylinders.push(Cylinder { ..third });
    for c in &mut arm.cylinders {
        c.law.damping = 0.0;
        c.law.stiffness = 5e3;
    }
    arm
}

#[test]
fn three_booms_with_unequal_modes_satisfy_the_lagrange_equations() {
    for formulation in [Formulation::Full, Formulation::Paper] {
        let model = Model::compile(&three_boom_arm(), formulation).unwrap();
        let nz = model.coordinates();
        assert_eq!(nz, 3 + 2 + 3 + 1);
        let ws = std::cell::RefCell::new(Workspace::new(&model));
        let mut z = vec![2.09, 0.52, -0.3];
        let mut zd = vec![0.3, -0.4, 0.5];
        for i in 3..nz {
            z.push(0.003 * i as f64);
            zd.push(0.05 * (i as f64).sin());
        }
        assert_lagrange(&model, &z, &zd);
        let m = model.mass_matrix(&z, &mut ws.borrow_mut());
        assert!(m.symmetric_eigenvalues().min() > 0.0);
    }
}

#[test]
fn paper_gravity_loads_only_the_angles_and_full_loads_the_modes_too() {
    let arm = arm_without_cylinders(2);
    let z = vec![2.09, 0.52, 0.0, 0.0, 0.0, 0.0];
    let zero = vec![0.0; 6];
    let paper = Model::compile(&arm, Formulation::Paper).unwrap();
    let full = Model::compile(&arm, Formulation::Full).unwrap();
    let mut ws = Workspace::new(&paper);
    paper.assemble(&z, &zero, DriveInputs::passive(), &mut ws);
    let fp = ws.force.clone();
    full.assemble(&z, &zero, DriveInputs::passive(), &mut ws);
    let ff = ws.force.clone();
    // Angles: -dV/dth of eq. 9, identical at q = 0.
    let g = 9.81;
    let q1 = -(650.0 / 2.0 + 550.0 + 150.0) * g * 7.5 * 2.09f64.cos();
    let q2 = -(550.0 / 2.0 + 150.0) * g * 8.5 * 0.52f64.cos();
    for (f, expected) in [(fp[0], q1), (fp[1], q2), (ff[0], q1), (ff[1], q2)] {
        assert!((f - expected).abs() < 1e-9 * expected.abs());
    }
    for i in 2..6 {
        assert_eq!(fp[i], 0.0);
    }
    // Full: Q_q1p = -int rho g cos(th) phi_p dx = -rho g cos th l (1 - cos p pi) / (p pi).
    let q11 = -650.0 / 7.5 * g * 2.09f64.cos() * 7.5 * 2.0 / PI;
    assert!((ff[2] - q11).abs() < 1e-9 * q11.abs(), "{} vs {q11}", ff[2]);
    assert!(ff[3].abs() < 1e-9 * q11.abs());
}

/// The fast assembly from inertia invariants equals the reference sum over mass points, for
/// every formulation, two and three booms, and several mode counts: both compute the same
/// quadrature sums, so they agree to rounding (1e-12 of the largest entry). The invariants C
/// are symmetric to the bit, with every platform mass.
#[test]
fn invariant_assembly_equals_the_sum_over_mass_points() {
    for mass in [80.0, 113.3, 150.0, 217.7, 299.9] {
        let mut arm = Arm::seed(2, [2e4, 1.5e4]);
        arm.platform.mass = mass;
        let c = Model::compile(&arm, Formulation::Paper)
            .unwrap()
            .invariants
            .coupling;
        assert!(
            (0..c.nrows()).all(|a| (0..a).all(|b| c[(a, b)].to_bits() == c[(b, a)].to_bits())),
            "platform {mass} kg"
        );
    }
    let mut arms = vec![three_boom_arm()];
    for modes in [0, 1, 2, 5] {
        arms.push(Arm::seed(modes, [2e4, 1.5e4]));
    }
    for arm in &arms {
        for formulation in [Formulation::Full, Formulation::Paper, Formulation::Rigid] {
            let model = Model::compile(arm, formulation).unwrap();
            let nz = model.coordinates();
            let mut ws = Workspace::new(&model);
            let mut z: Vec<f64> = vec![2.09, 0.52, -0.3][..model.boom_count()].to_vec();
            let mut zd: Vec<f64> = vec![0.3, -0.4, 0.5][..model.boom_count()].to_vec();
            for i in z.len()..nz {
                z.push(0.004 * ((i * 7) as f64).sin());
                zd.push(0.2 * ((i * 3) as f64).cos());
            }
            model.assemble(&z, &zd, DriveInputs::passive(), &mut ws);
            let (m_fast, f_fast) = (ws.mass.clone(), ws.force.clone());
            model.assemble_by_points(&z, &zd, &mut ws);
            let (m_ref, f_ref) = (ws.mass.clone(), ws.force.clone());
            let dm = (&m_fast - &m_ref).amax() / m_ref.amax();
            let df = (&f_fast - &f_ref).amax() / f_ref.amax();
            assert!(
                dm < 1e-12,
                "{formulation}, nz = {nz}: mass matrices differ by {dm:e}"
            );
            assert!(
                df < 1e-12,
                "{formulation}, nz = {nz}: forces differ by {df:e}"
            );
        }
    }
}

/// The platform acceleration W z'' + bias equals the time derivative of the platform velocity
/// along the motion: central differences over z(t +- h) = z +- h z' + h^2/2 z'',
/// z'(t +- h) = z' +- h z'' (error O(h^2) ~ 1e-8 relative for h = 1e-5 s, plus the z''' term
/// the expansion leaves out, of the same order), in both flexible formulations.
#[test]
fn platform_acceleration_is_the_derivative_of_its_velocity() {
    for formulation in [Formulation::Full, Formulation::Paper] {
        let arm = crate::model::Arm::seed(2, [3e4, 4e4]);
        let model = Model::compile(&arm, formulation).unwrap();
        let mut ws = crate::dynamics::Workspace::new(&model);
        let z = [2.0, 0.6, 1e-3, -2e-4, 5e-4, 1e-4];
        let zd = [0.3, -0.2, 0.05, 0.01, -0.03, 0.02];
        let mut zdd = vec![0.0; 6];
        model
            .accelerations(&z, &zd, DriveInputs::passive(), &mut ws, &mut zdd)
            .unwrap();
        let a = model.platform_acceleration(&z, &zd, &zdd, &mut ws);
        // The sampler's combined call gives the same position and acceleration.
        let (p, a_combined) = model.platform_position_and_acceleration(&z, &zd, &zdd, &mut ws);
        assert_eq!(p, model.platform_position(&z, &mut ws));
        assert_eq!(a_combined, a);
        let h = 1e-5;
        let shifted = |s: f64| {
            let zs: Vec<f64> = (0..6)
                .map(|i| z[i] + s * zd[i] + 0.5 * s * s * zdd[i])
                .collect();
            let zds: Vec<f64> = (0..6).map(|i| zd[i] + s * zdd[i]).collect();
            (zs, zds)
        };
        let (zp, zdp) = shifted(h);
        let (zm, zdm) = shifted(-h);
        let vp = model.platform_velocity(&zp, &zdp, &mut ws);
        let vm = model.platform_velocity(&zm, &zdm, &mut ws);
        for k in 0..2 {
            let fd = (vp[k] - vm[k]) / (2.0 * h);
            let scale = a[0].hypot(a[1]);
            assert!(
                (fd - a[k]).abs() < 1e-6 * scale,
                "{formulation}: {fd} vs {}",
                a[k]
            );
        }
    }
}

/// z'' and the cylinder forces at one fixed state of four arms (paper and full, passive and
/// with a stroke constraint, equal and unequal mode counts), recorded with the code of e554516,
/// before the right-hand side was compiled per size: the faster code does the same arithmetic
/// in the same order, but for the paper velocity terms, which are summed per boom since and
/// give the same bits at these states (their cross-boom modal couplings are below an ulp of
/// the rigid ones). The libm of x86-64 glibc gives the same bits, so there they must match
/// exactly; elsewhere sin and cos may round differently, and the check is to 1e-12 relative.
/// Re-record these values only for a deliberate change of the arithmetic.
#[test]
fn accelerations_match_the_values_recorded_before_the_fixed_size_code() {
    use crate::model::Drive;
    type Recorded = (usize, usize, Formulation, bool, &'static [f64], [f64; 2]);
    let recorded: [Recorded; 4] = [
        (
            2,
            2,
            Formulation::Paper,
            false,
            &[
                -38.805780709085724,
                -282.358992122437,
                343.19592724955305,
                -1881.5231036185953,
                1373.782419209192,
                -6415.542590023355,
            ],
            [2922.3829586355714, 57880.03887209135],
        ),
        (
            2,
            2,
            Formulation::Full,
            false,
            &[
                -39.00679115603986,
                -281.1934466051421,
                350.30725560694555,
                -1882.0571397785054,
                1356.632372927622,
                -6412.398535421759,
            ],
            [2962.000166859383, 57875.31493696534],
        ),
        (
            2,
            2,
            Formulation::Full,
            true,
            &[
                -123.94828560581755,
                -225.80769331370297,
                1780.349086439176,
                -3552.7724104781028,
                2205.0909481288813,
                -4093.310627211729,
            ],
            [-5427.7790019253225, 1138244.7846828946],
        ),
        (
            1,
            2,
            Formulation::Paper,
            true,
            &[
                -70.22321513204531,
                -110.46036701613838,
                1653.9388644826452,
                1930.1082953503421,
                -1106.3011564923045,
            ],
            [30032.424637087148, 1321710.9134360175],
        ),
    ];
    let exact = cfg!(all(
        target_arch = "x86_64",
        target_os = "linux",
        target_env = "gnu"
    ));
    for (m1, m2, formulation, stroke, acc, forces) in recorded {
        let mut arm = Arm::seed(2, [2e4, 1e4]);
        arm.booms[0].modes = m1;
        arm.booms[1].modes = m2;
        if stroke {
            arm.cylinders[1].drive = Drive::Stroke {};
        }
        let model = Model::compile(&arm, formulation).unwrap();
        let nz = model.coordinates();
        let mut z: Vec<f64> = (0..nz).map(|i| 1e-3 * (i as f64 - 2.5)).collect();
        z[..2].copy_from_slice(&[2.09, 0.52]);
        let zdot: Vec<f64> = (0..nz).map(|i| 0.1 * ((i * 7 % 5) as f64 - 2.0)).collect();
        let mut ws = Workspace::new(&model);
        let references = [[0.0; 3], [3.1, 0.05, -0.2]];
        let inputs = DriveInputs {
            chamber_pressures: &[],
            stroke_references: &references,
            force_offsets: &[],
        };
        let mut out = vec![0.0; nz];
        model
            .accelerations(&z, &zdot, inputs, &mut ws, &mut out)
            .unwrap();
        let got: Vec<f64> = out
            .iter()
            .copied()
            .chain(ws.cylinders.iter().map(|c| c.force))
            .collect();
        let want: Vec<f64> = acc.iter().copied().chain(forces).collect();
        assert_eq!(got.len(), want.len());
        let case = format!("({m1}, {m2}) modes, {formulation}, stroke {stroke}");
        for (g, w) in got.iter().zip(&want) {
            if exact {
                assert_eq!(g.to_bits(), w.to_bits(), "{case}: {g:?} against {w:?}");
            } else {
                assert!(
                    (g - w).abs() <= 1e-12 * w.abs(),
                    "{case}: {g:?} against {w:?}"
                );
            }
        }
    }
}
