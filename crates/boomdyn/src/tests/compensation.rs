//! Deflection compensation against independent predictions: the held static references bring
//! the arm to rest with its platform on the commanded point (found from the equations of
//! motion at rest, not from the compensation's equilibrium), the spline between the knots is
//! the per-instant compensation, and on a single flexible boom with a stroke servo the learned
//! references are the hand-derived linear inverse of the one-mode boom and, used on a boom of
//! more modes, place its platform the better the more modes the compensation's model has.

use crate::control::{Compensation, Reference};
use crate::model::{Drive, Formulation};
use crate::simulation::ArmSystem;
use crate::solve::OdeSystem;
use crate::study::case::Drives;
use crate::study::compensation::{with_corrections, KNOT_SPACING};
use crate::study::preset;
use crate::study::scenario::PreparedRun;
use crate::study::Scenario;
use nalgebra::DVector;

/// The state where g(t, x) = 0 for `system` (its references held), by Newton's method from
/// `guess` with the exact Jacobian of the equations of motion and drives; the least-squares
/// step of the SVD passes over the states that nothing changes at rest (the high-pass filter
/// without active damping has a zero row).
fn rest_state(system: &ArmSystem, guess: &[f64]) -> Vec<f64> {
    let n = system.dimension();
    let mut x = guess.to_vec();
    let mut g = vec![0.0; n];
    for _ in 0..40 {
        system.rhs(0.0, &x, &mut g);
        let jacobian = system
            .jacobian(0.0, &x)
            .expect("the Jacobian exists at rest");
        let eps = 1e-12 * jacobian.amax();
        let step = jacobian
            .svd(true, true)
            .solve(&DVector::from_column_slice(&g), eps)
            .unwrap();
        for (xi, s) in x.iter_mut().zip(step.iter()) {
            *xi -= s;
        }
        if step.amax() < 1e-15 {
            break;
        }
    }
    system.rhs(0.0, &x, &mut g);
    let scale = x.iter().fold(1.0f64, |m, v| m.max(v.abs()));
    assert!(
        g.iter().all(|v| v.abs() < 1e-9 * scale),
        "not at rest: {g:?}"
    );
    x
}

/// The platform of the seed arm at the chord angles `theta` (rad), written out by hand:
/// P = l1 e1 + l2 e2 (the modes vanish at the tips).
fn seed_platform(theta: &[f64]) -> [f64; 2] {
    let (l1, l2) = (7.5, 8.5);
    [
        l1 * theta[0].cos() + l2 * theta[1].cos(),
        l1 * theta[0].sin() + l2 * theta[1].sin(),
    ]
}

/// The static compensation at a fixed pose: the references it gives for the luffing arm's final
/// pose, held by the hydraulic drives (and by stroke servos), bring the flexible arm to rest
/// (g(x) = 0 of the whole driven system, found by Newton from a perturbed state) with its
/// platform at the rigid arm's point there to 1e-9 m. The uncompensated references (the rigid
/// arm's cylinder lengths) leave it millimetres away.
#[test]
fn held_static_references_put_the_platform_on_the_command_to_1e_9_m() {
    let pose = [2.09 - 20f64.to_radians(), 0.52];
    let target = seed_platform(&pose);
    for stroke in [false, true] {
        let mut s = preset("luffing").unwrap();
        if stroke {
            for c in &mut s.cylinders {
                c.drive = Drive::Stroke {};
            }
        }
        s.initial.theta = pose.to_vec();
        let prepared = s.prepare("test").unwrap();
        let (references, _) = prepared
            .static_references(Formulation::Full, &pose)
            .unwrap();
        let case = prepared
            .uncompensated_case(Formulation::Full, Drives::AsGiven)
            .unwrap();
        let nz = case.model.coordinates();
        let rigid = prepared
            .uncompensated_case(Formulation::Rigid, Drives::Ideal)
            .unwrap();
        for (held, miss_at_least) in [(references, 0.0), (rigid_lengths(&rigid), 1e-3)] {
            let mut actuation = case.actuation.clone();
            actuation.references = held.iter().map(|&y| Reference::hold(y)).collect();
            let system = ArmSystem::driven(case.model.clone(), actuation).unwrap();
            // Start away from the answer: angles off by 1 mrad, deflection halved, pressures off.
            let mut guess = case.x0.clone();
            guess[0] += 1e-3;
            guess[1] -= 1e-3;
            for q in &mut guess[2..nz] {
                *q *= 0.5;
            }
            for p in guess.iter_mut().skip(2 * nz) {
                *p *= 1.01;
            }
            let x = rest_state(&system, &guess);
            let mut ws = crate::dynamics::Workspace::new(&case.model);
            let p = case.model.platform_position(&x[..nz], &mut ws);
            let miss = (p[0] - target[0]).hypot(p[1] - target[1]);
            if miss_at_least == 0.0 {
                assert!(miss < 1e-9, "stroke {stroke}: {miss:e} m from the command");
            } else {
                assert!(
                    miss > miss_at_least,
                    "stroke {stroke}: uncompensated {miss:e} m"
                );
            }
        }
    }
}

/// The cylinder lengths of the rigid case's start (its references at t = 0).
fn rigid_lengths(rigid: &crate::study::case::Case) -> Vec<f64> {
    rigid
        .actuation
        .references
        .iter()
        .map(|r| r.sample(0.0)[0])
        .collect()
}

/// The static correction of `luffing` and `unfold` between its knots (0.1 s apart) is the
/// compensation computed at that instant: at every midpoint between knots the compensated
/// reference differs from the per-instant static references by less than 1e-8 m (measured
/// 1.4e-10 m on luffing, 3.5e-9 m on unfold: the clamped spline's h^4 error on a correction
/// that changes by millimetres over seconds), five orders below the 0.5 mm that the platform is
/// to be placed to.
#[test]
fn the_static_correction_between_knots_is_the_per_instant_one() {
    for name in ["luffing", "unfold"] {
        let mut s = preset(name).unwrap();
        s.control.compensation = Compensation::Static;
        let prepared = s.prepare(name).unwrap();
        let case = prepared.case(Formulation::Full, Drives::AsGiven).unwrap();
        let twin = prepared
            .uncompensated_case(Formulation::Rigid, Drives::Ideal)
            .unwrap();
        let end = case.actuation.motion_end();
        let command = prepared
            .commanded_path(&twin.actuation.references, end, KNOT_SPACING)
            .unwrap();
        let knots = command.poses.len();
        let mut midpoints: Vec<f64> = (0..knots - 1)
            .map(|i| (i as f64 + 0.5) * command.step)
            .collect();
        midpoints.push(end + 1.0);
        let mut worst = 0.0f64;
        for (i, t) in midpoints.into_iter().enumerate() {
            let lengths: Vec<f64> = twin
                .actuation
                .references
                .iter()
                .map(|r| r.sample(t)[0])
                .collect();
            let pose = crate::study::case::pose_for_lengths(
                &prepared.arm,
                &[0, 1],
                &lengths,
                &command.poses[i.min(knots - 1)],
            )
            .unwrap();
            let (exact, _) = prepared
                .static_references(Formulation::Full, &pose)
                .unwrap();
            for (r, y) in case.actuation.references.iter().zip(&exact) {
                worst = worst.max((r.sample(t)[0] - y).abs());
            }
        }
        assert!(worst < 1e-8, "{name}: {worst:e} m");
    }
}

/// One boom (l = 5 m, 500 kg, EI = 2e7 N m^2, 2 % damping, no gravity) on an ideal stroke
/// servo from the ground point (0, -1) m to the boom at a = 1.5 m, a 100 kg platform, no
/// piston mass; the cylinder extends by 5 cm in 2 s after 0.5 s at rest.
fn stroke_boom(modes: usize) -> Scenario {
    let text = format!(
        r#"
name = "stroke boom"
formulation = "full"
gravity = 0.0
[time]
t_end = 4.0
dt_out = 0.01
[solver]
rtol = 1e-9
atol = 1e-12
[platform]
mass = 100.0
[[booms]]
length = 5.0
mass = 500.0
bending_stiffness = 2e7
modes = {modes}
damping_ratio = 0.02
[[cylinders]]
base = {{ ground = [0.0, -1.0] }}
rod = {{ boom = 1, at = 1.5 }}
preload = "hold"
piston_mass = 0.0
drive = {{ kind = "stroke" }}
[initial]
theta = [0.5]
dtheta = [0.0]
at_equilibrium = true
[manoeuvre]
cylinders = [{{ segments = [{{ duration = 0.5 }}, {{ duration = 2.0, stroke = 0.05 }}] }}]
[control]
compensation = "dynamic"
"#
    );
    Scenario::from_toml_str(&text).unwrap()
}

/// The dynamic correction learned on `model` (its own command) on its knots (m) and their
/// spacing (s), and the largest and the RMS platform error during the motion of `plant` run
/// with it and without, against the plant's command (m).
fn learned_on(model: &PreparedRun, plant: &PreparedRun) -> (Vec<f64>, f64, [f64; 2], [f64; 2]) {
    let twin = |p: &PreparedRun| {
        p.uncompensated_case(Formulation::Rigid, Drives::Ideal)
            .unwrap()
            .actuation
            .references
    };
    let case = model
        .uncompensated_case(Formulation::Full, Drives::AsGiven)
        .unwrap();
    let end = case.actuation.motion_end();
    let references = case.actuation.references;
    let learning = model.learning_filter(&references).unwrap();
    let step = learning.step;
    let command = model.commanded_path(&twin(model), end, step).unwrap();
    let fixed = model
        .static_corrections(Formulation::Full, &references, &command)
        .unwrap();
    let learned = model
        .learned_corrections(Formulation::Full, &command, fixed, &learning, end)
        .unwrap();
    let delta: Vec<f64> = learned[0].as_ref().unwrap().values().to_vec();
    let base = plant
        .uncompensated_case(Formulation::Full, Drives::AsGiven)
        .unwrap();
    let errors = |case: &crate::study::case::Case| {
        let plant_command = plant.commanded_path(&twin(plant), end, step).unwrap();
        let grid = crate::solve::OutputGrid {
            t_end: end,
            dt_out: plant_command.step,
        };
        let run = case
            .simulate(grid, &plant.solver, &mut crate::simulation::unobserved)
            .unwrap();
        let p = &run.results.platform;
        let e: Vec<f64> = plant_command
            .platform
            .iter()
            .enumerate()
            .map(|(i, c)| (p.x[i] - c[0]).hypot(p.y[i] - c[1]))
            .collect();
        let rms = (e.iter().map(|v| v * v).sum::<f64>() / e.len() as f64).sqrt();
        [e.iter().copied().fold(0.0, f64::max), rms]
    };
    let uncompensated = errors(&base);
    let compensated = errors(&with_corrections(&base, learned));
    (delta, step, compensated, uncompensated)
}

/// The hand-derived linear inverse of the one-mode stroke boom, delta(t) = J_q q(t).
///
/// Linearized about q = 0 with the platform angle prescribed, theta = theta*(t) (the rigid
/// boom's angle on the uncompensated reference), the constraint force lambda follows from the
/// angle equation and the mode equation becomes
///   (m_qq - r m_thq) q'' + c q' + k q = (r m_thth - m_thq) theta*'',   r = J_q / J_th = phi(a) / a,
/// with, for phi = sin(pi x / l) and rho = m / l: m_thth = rho l^3 / 3 + m_p l^2,
/// m_thq = rho l^2 / pi, m_qq = rho l / 2, k = EI (pi / l)^4 l / 2, c = 2 zeta sqrt(k m_qq).
/// Here m_qq - r m_thq < 0: the zero dynamics are hyperbolic (the boom is non-minimum phase in
/// its platform angle), so the bounded inverse is non-causal, the convolution of the forcing
/// with the two-sided Green's function of q'' + a1 q' + a0 q = u (roots s1 < 0 < s2):
/// g(t) = -e^(s1 t) / (s2 - s1) for t > 0 and -e^(s2 t) / (s2 - s1) for t < 0.
/// theta*(t) from the law of cosines: y^2 = a^2 + 1 + 2 a sin theta.
fn hand_inverse(times: &[f64], reference: &Reference) -> Vec<f64> {
    let (l, m, m_p, ei, zeta, a) = (5.0f64, 500.0, 100.0, 2e7, 0.02, 1.5);
    let pi = std::f64::consts::PI;
    let rho = m / l;
    let m_thth = rho * l.powi(3) / 3.0 + m_p * l * l;
    let m_thq = rho * l * l / pi;
    let m_qq = rho * l / 2.0;
    let k = ei * (pi / l).powi(4) * l / 2.0;
    let c = 2.0 * zeta * (k * m_qq).sqrt();
    let phi_a = (pi * a / l).sin();
    let r = phi_a / a;
    let mass = m_qq - r * m_thq;
    assert!(mass < 0.0, "the zero dynamics of this boom are hyperbolic");
    let theta = |t: f64| {
        let y = reference.sample(t)[0];
        ((y * y - a * a - 1.0) / (2.0 * a)).asin()
    };
    // q'' + a1 q' + a0 q = u, u = forcing / mass.
    let (a1, a0) = (c / mass, k / mass);
    let disc = (a1 * a1 - 4.0 * a0).sqrt();
    let (s1, s2) = ((-a1 - disc) / 2.0, (-a1 + disc) / 2.0);
    let dt = 1e-4;
    let h = 1e-3;
    let grid: Vec<f64> = (0..=(4.5 / dt) as usize)
        .map(|i| -0.5 + i as f64 * dt)
        .collect();
    let u: Vec<f64> = grid
        .iter()
        .map(|&t| {
            let acc = (theta(t + h) - 2.0 * theta(t) + theta(t - h)) / (h * h);
            (r * m_thth - m_thq) * acc / mass
        })
        .collect();
    times
        .iter()
        .map(|&t| {
            let q: f64 = grid
                .iter()
                .zip(&u)
                .map(|(&tau, &f)| {
                    let s = t - tau;
                    let g = if s > 0.0 {
                        -(s1 * s).exp()
                    } else {
                        -(s2 * s).exp()
                    } / (s2 - s1);
                    g * f * dt
                })
                .sum();
            let th = theta(t);
            let y = reference.sample(t)[0];
            // J_q = phi(a) u.n = phi(a) cos(theta) / y.
            phi_a * th.cos() / y * q
        })
        .collect()
}

/// On the one-mode stroke boom the learned correction is the hand-derived linear inverse to 2 %
/// of its peak inside the motion, 0.1 s from its ends (measured 1.7 %), and to 20 % over the
/// whole motion (measured 16.6 %, at its end: the learning's low pass smooths the inverse's
/// sharp, non-causal onsets, and the knots end with the motion); the largest platform error
/// falls to a fifth or less (measured 0.15). The compensated run's RMS platform error during
/// the motion falls as the compensation's model gains modes, used on a three-mode boom: a
/// rigid model (no correction) leaves the uncompensated error (measured 8.6e-5 m), one mode
/// removes most of it (1.1e-5 m), two more than half of the rest (4.9e-6 m); the third mode,
/// excited 3 times less at the cylinder (sin(0.9 pi) against sin(0.3 pi)) and well above the
/// low pass, changes it by less than 1 % (measured -0.3 %): what is left is the part of the
/// inverse above the learning's bandwidth.
#[test]
fn learned_references_are_the_linear_inverse_and_improve_with_modes() {
    let one = stroke_boom(1).prepare("one mode").unwrap();
    let (delta, step, compensated, uncompensated) = learned_on(&one, &one);
    let reference = one
        .uncompensated_case(Formulation::Full, Drives::AsGiven)
        .unwrap()
        .actuation
        .references[0]
        .clone();
    let times: Vec<f64> = (0..delta.len()).map(|i| i as f64 * step).collect();
    let inverse = hand_inverse(&times, &reference);
    let peak = inverse.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    // The learning's low pass (sigma = 0.044 s here) smooths the inverse's sharp onsets at
    // the motion's ends (the hyperbolic zero dynamics' e^(-208 |t| / s)): compared inside,
    // 0.1 s from either end, and over the whole run with room for that smoothing.
    let worst = |inside: bool| {
        delta
            .iter()
            .zip(&inverse)
            .zip(&times)
            .filter(|(_, &t)| !inside || (0.6..=2.4).contains(&t))
            .map(|((d, i), _)| (d - i).abs())
            .fold(0.0, f64::max)
    };
    assert!(peak > 1e-6, "a correction worth testing: {peak:e} m");
    assert!(
        worst(true) < 0.02 * peak,
        "inside: {:e} m of {peak:e} m",
        worst(true)
    );
    assert!(
        worst(false) < 0.2 * peak,
        "overall: {:e} m of {peak:e} m",
        worst(false)
    );
    assert!(
        compensated[0] < 0.2 * uncompensated[0],
        "{compensated:?} vs {uncompensated:?} m"
    );

    let plant = stroke_boom(3).prepare("three modes").unwrap();
    // RMS over the motion: the largest error sits at the motion's end, the last knot, where
    // the learning sees only the start of its correction's effect.
    let errors: Vec<f64> = (0..=3)
        .map(|n| learned_on(&stroke_boom(n).prepare("model").unwrap(), &plant).2[1])
        .collect();
    let (_, _, _, uncompensated) = learned_on(&stroke_boom(0).prepare("rigid").unwrap(), &plant);
    let uncompensated = uncompensated[1];
    assert!(
        (errors[0] - uncompensated).abs() < 1e-3 * uncompensated,
        "{errors:?} vs {uncompensated:e}"
    );
    assert!(errors[1] < 0.2 * errors[0], "{errors:?}");
    assert!(errors[2] < 0.6 * errors[1], "{errors:?}");
    assert!(errors[3] < 1.01 * errors[2], "{errors:?}");
}

/// Shaping comes first, then the compensation: the compensated references of a shaped
/// manoeuvre are the shaped ones plus a correction, the ideal twin keeps the shaped,
/// uncompensated ones, and an arm the references cannot place is refused naming the field.
#[test]
fn compensation_follows_the_shaper_and_needs_a_driven_cylinder_per_boom() {
    let mut s = preset("luffing").unwrap();
    s.control.shaper = crate::control::ShaperChoice::Zvd;
    let shaped = s.prepare("shaped").unwrap();
    s.control.compensation = Compensation::Static;
    let compensated = s.prepare("compensated").unwrap();
    let plain = shaped.case(Formulation::Full, Drives::AsGiven).unwrap();
    let case = compensated
        .case(Formulation::Full, Drives::AsGiven)
        .unwrap();
    let twin = compensated.case(Formulation::Rigid, Drives::Ideal).unwrap();
    let plain_twin = shaped.case(Formulation::Rigid, Drives::Ideal).unwrap();
    for t in [0.0, 2.0, 4.5, 6.6, 9.0] {
        for j in 0..2 {
            let r = &case.actuation.references[j];
            assert_eq!(
                r.uncompensated().sample(t),
                plain.actuation.references[j].sample(t)
            );
            assert_eq!(
                twin.actuation.references[j].sample(t),
                plain_twin.actuation.references[j].sample(t)
            );
        }
    }
    let end = case.actuation.motion_end();
    assert_eq!(end, plain.actuation.motion_end());
    let moved = (case.actuation.references[0].sample(end)[0]
        - plain.actuation.references[0].sample(end)[0])
        .abs();
    assert!(moved > 1e-4, "the correction at the end: {moved:e} m");

    let mut passive = preset("hold").unwrap();
    passive.control.compensation = Compensation::Dynamic;
    let e = passive.validate("hold").unwrap_err().to_string();
    assert!(
        e.contains("control.compensation") && e.contains("\"dynamic\"") && e.contains("expected"),
        "{e}"
    );
}

/// The issue's targets on the presets, as the control study measures them. Dynamic: the
/// largest path error during the motion at least 5 times smaller than uncompensated (measured
/// 11.7 and 5.8 times on luffing and unfold), with no more residual vibration (measured 29-42 %
/// less peak and RMS acceleration and detrended peak-to-peak). Static: the platform of the
/// luffing arm settles on the commanded point, 0.5 mm or closer (measured 2.7e-5 m after 100 s;
/// at the end of the preset's 12.5 s the position loops still creep: 4.6 mm).
#[test]
fn compensation_meets_its_targets_on_the_presets() {
    for name in ["luffing", "unfold"] {
        let rows = crate::study::control::control_study(&preset(name).unwrap(), name, &mut |_| {})
            .unwrap();
        let row = |v: &str| {
            let r = rows.iter().find(|r| r.variant == v).unwrap();
            assert!(r.failure.is_none(), "{name} {v}: {:?}", r.failure);
            &r.metrics
        };
        let (none, dynamic) = (row("uncontrolled"), row("dynamic compensation"));
        let ratio = none.platform_path_error_max_m / dynamic.platform_path_error_max_m;
        assert!(ratio >= 5.0, "{name}: path error {ratio:.2} times smaller");
        for (what, a, b) in [
            (
                "peak acceleration",
                dynamic.residual_peak_acceleration_m_s2,
                none.residual_peak_acceleration_m_s2,
            ),
            (
                "RMS acceleration",
                dynamic.residual_rms_acceleration_m_s2,
                none.residual_rms_acceleration_m_s2,
            ),
            (
                "detrended peak-to-peak",
                dynamic.residual_vibration_peak_to_peak_m,
                none.residual_vibration_peak_to_peak_m,
            ),
        ] {
            assert!(a <= b, "{name} {what}: {a:e} against {b:e} uncompensated");
        }
    }
    let mut s = preset("luffing").unwrap();
    s.control.compensation = Compensation::Static;
    s.time.t_end = 100.0;
    s.time.dt_out = 0.05;
    let outcome = crate::study::run::run(&s, "luffing", &mut crate::study::run::quiet).unwrap();
    let m = &outcome.metrics;
    assert!(m.platform_path_error_final_m < 5e-4, "{m:?}");
}
