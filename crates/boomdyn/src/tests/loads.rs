//! Internal loads against independent computations: hand statics of the held arm, d'Alembert
//! forces from finite differences of the momentum of the part beyond a section, and the
//! bending moment of the mode series.

use crate::analysis::loads::{arm_loads, DEFAULT_SECTIONS};
use crate::analysis::statics::hold_preloads;
use crate::model::{Arm, Formulation, Model};
use crate::simulation::{simulate, RunResult};
use crate::solve::{OutputGrid, SolverSettings};

const POSE: [f64; 2] = [2.09, 0.52];
const G: f64 = 9.81;

fn run(model: &Model, x0: &[f64], t_end: f64, dt_out: f64, rtol: f64) -> RunResult {
    let settings = SolverSettings {
        rtol,
        atol: rtol * 1e-3,
        ..Default::default()
    };
    let run = simulate(
        model,
        x0,
        OutputGrid { t_end, dt_out },
        &settings,
        &mut crate::simulation::unobserved,
    )
    .unwrap();
    assert!(run.failure.is_none(), "{:?}", run.failure);
    run
}

fn cross(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

fn unit(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    let d = [b[0] - a[0], b[1] - a[1]];
    let l = d[0].hypot(d[1]);
    [d[0] / l, d[1] / l]
}

/// A point force `f` at `r`.
type PointForce = ([f64; 2], [f64; 2]);

/// (N, V, M) at abscissa `x` of a straight boom from `base` at angle `theta`, line density `rho`
/// from `x` to `length`, with the point forces `loads` beyond the section.
fn hand_section(
    base: [f64; 2],
    theta: f64,
    rho: f64,
    length: f64,
    x: f64,
    loads: &[PointForce],
) -> [f64; 3] {
    let (e, n) = ([theta.cos(), theta.sin()], [-theta.sin(), theta.cos()]);
    let at = |s: f64| [base[0] + s * e[0], base[1] + s * e[1]];
    let r = at(x);
    // The boom's own weight beyond x, at its centre.
    let w = rho * (length - x) * G;
    let mut all = vec![(at(0.5 * (x + length)), [0.0, -w])];
    all.extend_from_slice(loads);
    let (mut s, mut m) = ([0.0; 2], 0.0);
    for (p, f) in all {
        s[0] += f[0];
        s[1] += f[1];
        m += cross([p[0] - r[0], p[1] - r[1]], f);
    }
    [e[0] * s[0] + e[1] * s[1], n[0] * s[0] + n[1] * s[1], m]
}

/// The seed's rigid arm held at rest at its pose by the hold preloads: N, V and M along both
/// booms equal the hand statics of a beam with its own weight and point loads (the platform,
/// the cylinder forces, boom 2 on boom 1), and the moments at both pins vanish.
#[test]
fn held_rigid_arm_moment_and_shear_diagrams_match_hand_statics() {
    let arm = Arm::seed(0, [0.0, 0.0]);
    let f0 = hold_preloads(&arm, &POSE).unwrap();
    let arm = Arm::seed(0, [f0[0], f0[1]]);
    let model = Model::compile(&arm, Formulation::Rigid).unwrap();
    let run = run(&model, &[POSE[0], POSE[1], 0.0, 0.0], 0.01, 0.01, 1e-10);
    let loads = arm_loads(&model, &run.results, DEFAULT_SECTIONS);
    let (l1, l2, mp) = (7.5, 8.5, 150.0);
    let (rho1, rho2) = (650.0 / l1, 550.0 / l2);
    let e = |t: f64| [t.cos(), t.sin()];
    let along = |b: [f64; 2], t: f64, s: f64| [b[0] + s * e(t)[0], b[1] + s * e(t)[1]];
    let o = [0.0, 0.0];
    let tip1 = along(o, POSE[0], l1);
    let (a, b) = ([-0.9, -0.9], along(o, POSE[0], 1.8));
    let (c, d) = (along(o, POSE[0], l1 - 1.8), along(tip1, POSE[1], 0.9));
    let (u1, u2) = (unit(a, b), unit(c, d));
    let force = |u: [f64; 2], f: f64| [u[0] * f, u[1] * f];
    let platform = (along(tip1, POSE[1], l2), [0.0, -mp * G]);
    let scale = (rho2 * l2 + mp) * G * l2;
    let mut checked = 0;
    for s in &loads.sections {
        let x = s.section.abscissa;
        let expected = if s.section.boom == 2 {
            let mut point = vec![platform];
            if x <= 0.9 + 1e-9 {
                point.push((d, force(u2, f0[1])));
            }
            hand_section(tip1, POSE[1], rho2, l2, x, &point)
        } else {
            // Everything on boom 2 is beyond every section of boom 1.
            let mut point = vec![
                platform,
                (along(tip1, POSE[1], 0.5 * l2), [0.0, -rho2 * l2 * G]),
                (d, force(u2, f0[1])),
            ];
            if x <= l1 - 1.8 + 1e-9 {
                point.push((c, force(u2, -f0[1])));
            }
            if x <= 1.8 + 1e-9 {
                point.push((b, force(u1, f0[0])));
            }
            hand_section(o, POSE[0], rho1, l1, x, &point)
        };
        let got = [s.axial[0], s.shear[0], s.moment[0]];
        for q in 0..3 {
            // The held arm rests to the solver's tolerance (rtol 1e-10): its inertia is far
            // below 1e-9 of the loads; the summation itself is exact for a uniform rigid boom.
            let tol = 1e-8 * if q == 2 { scale } else { scale / l2 };
            assert!(
                (got[q] - expected[q]).abs() < tol,
                "boom {} x = {x}: quantity {q}: {} against hand {}",
                s.section.boom,
                got[q],
                expected[q]
            );
        }
        checked += 1;
    }
    // 21 per boom, plus 1.8 and 5.7 on boom 1 and 0.9 on boom 2.
    assert_eq!(checked, 2 * DEFAULT_SECTIONS + 3);
    for j in &loads.joints {
        assert!(
            j.moment[0].abs() < 1e-8 * scale,
            "pin {}: {}",
            j.boom,
            j.moment[0]
        );
    }
    // The static loads of a held arm are its loads at rest.
    let at_rest = loads.at_rest.as_ref().unwrap();
    for (s, st) in loads.sections.iter().zip(&at_rest.sections) {
        assert!((s.moment[0] - st[2]).abs() < 1e-8 * scale);
    }
}

/// Momentum P (kg m/s), angular momentum about `about` (kg m^2/s) and moment of the weight
/// about `about` (N m) of the part of the rigid two-boom arm beyond abscissa `x` of boom `boom`
/// (0-based), from its angles `th` and rates `w`, plus its total weight (N). Midpoint rule with
/// 4000 cells per boom: exact for P (linear in s), 1/(12 4000^2) = 5e-9 relative for the
/// second moments.
fn beyond(arm: &Arm, th: [f64; 2], w: [f64; 2], boom: usize, x: f64, about: [f64; 2]) -> [f64; 5] {
    let (l1, l2) = (arm.booms[0].length, arm.booms[1].length);
    let e = |t: f64| [t.cos(), t.sin()];
    let n = |t: f64| [-t.sin(), t.cos()];
    let tip1 = [l1 * e(th[0])[0], l1 * e(th[0])[1]];
    let vtip1 = [l1 * w[0] * n(th[0])[0], l1 * w[0] * n(th[0])[1]];
    let mut out = [0.0; 5];
    let mut add = |r: [f64; 2], v: [f64; 2], m: f64| {
        let lever = [r[0] - about[0], r[1] - about[1]];
        out[0] += m * v[0];
        out[1] += m * v[1];
        out[2] += m * cross(lever, v);
        out[3] += cross(lever, [0.0, -m * G]);
        out[4] += m * G;
    };
    let cells = 4000;
    for k in boom..2 {
        let (base, vbase, l, t, om) = if k == 0 {
            ([0.0, 0.0], [0.0, 0.0], l1, th[0], w[0])
        } else {
            (tip1, vtip1, l2, th[1], w[1])
        };
        let start = if k == boom { x } else { 0.0 };
        let rho = arm.booms[k].mass / l;
        let ds = (l - start) / cells as f64;
        for i in 0..cells {
            let s = start + (i as f64 + 0.5) * ds;
            let r = [base[0] + s * e(t)[0], base[1] + s * e(t)[1]];
            let v = [vbase[0] + s * om * n(t)[0], vbase[1] + s * om * n(t)[1]];
            add(r, v, rho * ds);
        }
    }
    let pt = [tip1[0] + l2 * e(th[1])[0], tip1[1] + l2 * e(th[1])[1]];
    let vp = [
        vtip1[0] + l2 * w[1] * n(th[1])[0],
        vtip1[1] + l2 * w[1] * n(th[1])[1],
    ];
    add(pt, vp, arm.platform.mass);
    out
}

/// The rigid arm collapsing (f0 = 0; the piston masses still push): the section loads equal
/// the d'Alembert balance of the part beyond the section formed independently, with the
/// momentum P and the angular momentum H_A about the moving section point A differentiated
/// in time by central differences:
///   S = sum F_ext - dP/dt,   M = sum (r - A) x F_ext - (dH_A/dt + v_A x P).
#[test]
fn moving_arm_section_loads_equal_dalembert_forces_from_momentum_differences() {
    let arm = Arm::seed(0, [0.0, 0.0]);
    let model = Model::compile(&arm, Formulation::Rigid).unwrap();
    let dt = 1e-3;
    let run = run(&model, &[POSE[0], POSE[1], 0.0, 0.0], 0.6, dt, 1e-11);
    let r = &run.results;
    let loads = arm_loads(&model, r, DEFAULT_SECTIONS);
    let th = |i: usize| [r.booms[0].angle[i], r.booms[1].angle[i]];
    let w = |i: usize| {
        [
            r.booms[0].angular_velocity[i],
            r.booms[1].angular_velocity[i],
        ]
    };
    let l1 = 7.5;
    let e = |t: f64| [t.cos(), t.sin()];
    let n = |t: f64| [-t.sin(), t.cos()];
    let along = |b: [f64; 2], t: f64, s: f64| [b[0] + s * e(t)[0], b[1] + s * e(t)[1]];
    let weight = (650.0 + 550.0 + 150.0) * G;
    let (mut worst_force, mut worst_moment, mut inertia) = (0.0f64, 0.0f64, 0.0f64);
    for s in &loads.sections {
        let (boom, x) = (s.section.boom - 1, s.section.abscissa);
        // Position and velocity of the section point.
        let point = |i: usize| -> ([f64; 2], [f64; 2]) {
            let (t, om) = (th(i), w(i));
            if boom == 0 {
                (
                    along([0.0; 2], t[0], x),
                    [x * om[0] * n(t[0])[0], x * om[0] * n(t[0])[1]],
                )
            } else {
                (
                    along(along([0.0; 2], t[0], l1), t[1], x),
                    [
                        l1 * om[0] * n(t[0])[0] + x * om[1] * n(t[1])[0],
                        l1 * om[0] * n(t[0])[1] + x * om[1] * n(t[1])[1],
                    ],
                )
            }
        };
        for i in (25..r.len() - 1).step_by(50) {
            let (a, va) = point(i);
            let now = beyond(&arm, th(i), w(i), boom, x, a);
            let before = beyond(&arm, th(i - 1), w(i - 1), boom, x, point(i - 1).0);
            let after = beyond(&arm, th(i + 1), w(i + 1), boom, x, point(i + 1).0);
            let dp = [
                (after[0] - before[0]) / (2.0 * dt),
                (after[1] - before[1]) / (2.0 * dt),
            ];
            let dh = (after[2] - before[2]) / (2.0 * dt);
            let mut f = [0.0, -now[4]];
            let mut m = now[3];
            // Cylinder forces on the points beyond: (cylinder, end point, axis, sign).
            let t = th(i);
            let tip1 = along([0.0; 2], t[0], l1);
            let (pa, pb) = ([-0.9, -0.9], along([0.0; 2], t[0], 1.8));
            let (pc, pd) = (along([0.0; 2], t[0], l1 - 1.8), along(tip1, t[1], 0.9));
            let mut ends = Vec::new();
            if boom == 0 && x <= 1.8 + 1e-9 {
                ends.push((0, pb, unit(pa, pb), 1.0));
            }
            if boom == 0 && x <= l1 - 1.8 + 1e-9 {
                ends.push((1, pc, unit(pc, pd), -1.0));
            }
            if boom == 0 || x <= 0.9 + 1e-9 {
                ends.push((1, pd, unit(pc, pd), 1.0));
            }
            for (j, p, u, sign) in ends {
                let fj = sign * r.cylinders[j].force[i];
                let fv = [fj * u[0], fj * u[1]];
                f[0] += fv[0];
                f[1] += fv[1];
                m += cross([p[0] - a[0], p[1] - a[1]], fv);
            }
            let expected_s = [f[0] - dp[0], f[1] - dp[1]];
            let expected_m = m - (dh + cross(va, [now[0], now[1]]));
            let tt = th(i)[boom];
            let got_s = [
                s.axial[i] * e(tt)[0] + s.shear[i] * n(tt)[0],
                s.axial[i] * e(tt)[1] + s.shear[i] * n(tt)[1],
            ];
            worst_force = worst_force
                .max((got_s[0] - expected_s[0]).abs())
                .max((got_s[1] - expected_s[1]).abs());
            worst_moment = worst_moment.max((s.moment[i] - expected_m).abs());
            inertia = inertia.max(dp[0].hypot(dp[1]));
        }
    }
    eprintln!("force {worst_force} N, moment {worst_moment} N m, inertia {inertia} N");
    // The inertia is a real part of the loads here (dP/dt reaches a good part of the weight).
    assert!(inertia > 0.05 * weight, "{inertia}");
    // Central differences over 1 ms: error dt^2/6 P''' with P''' of order m g / (0.1 s)^2,
    // about 2e-6 of the weight; the solver (rtol 1e-11) and the midpoint rule (5e-9) are below.
    assert!(worst_force < 1e-5 * weight, "force: {worst_force} N");
    assert!(
        worst_moment < 1e-5 * weight * 16.0,
        "moment: {worst_moment} N m"
    );
}

/// The free arm (no cylinders) falling in `full` with 12 modes per boom: the bending moment by
/// force summation equals EI v'' of the mode series inside the booms, where the moment is smooth
/// (no point loads there), to within what the mode series leaves out; with 3 modes the
/// difference is ten times larger or more. The moments at the pins vanish, as the exact Lagrange equations require.
#[test]
fn force_summation_and_modal_bending_moment_agree_where_the_modes_converged() {
    let difference = |modes: usize| -> (f64, f64, f64) {
        let mut arm = Arm::seed(modes, [0.0, 0.0]);
        arm.cylinders.clear();
        let model = Model::compile(&arm, Formulation::Full).unwrap();
        let mut x0 = vec![0.0; 2 * model.coordinates()];
        x0[..2].copy_from_slice(&POSE);
        let run = run(&model, &x0, 0.2, 0.01, 1e-9);
        let loads = arm_loads(&model, &run.results, DEFAULT_SECTIONS);
        let (mut worst, mut peak, mut pin) = (0.0f64, 0.0f64, 0.0f64);
        for i in 5..loads.time.len() {
            for s in &loads.sections {
                peak = peak.max(s.moment[i].abs());
                let l = arm.booms[s.section.boom - 1].length;
                let x = s.section.abscissa;
                if x > 0.1 * l && x < 0.9 * l {
                    worst = worst.max((s.moment[i] - s.modal_moment[i]).abs());
                }
            }
            for j in &loads.joints {
                pin = pin.max(j.moment[i].abs());
            }
        }
        eprintln!("{modes} modes: worst {worst}, peak {peak}, pin {pin}");
        (worst, peak, pin)
    };
    let (coarse, _, _) = difference(3);
    let (fine, peak, pin) = difference(12);
    assert!(peak > 100.0, "the falling arm bends: {peak} N m");
    // The sine coefficients of a smooth moment that vanishes at both pins fall like 1/p^3:
    // 3 modes leave 1.7 % of the peak, 12 modes 0.05 % (measured); the bounds keep a factor 4.
    assert!(fine < 2e-3 * peak, "12 modes: {fine} of {peak} N m");
    assert!(
        fine < 0.1 * coarse,
        "12 modes {fine} against 3 modes {coarse} N m"
    );
    assert!(pin < 1e-6 * peak, "pin moment {pin} N m");
}

/// The held rigid arm on a chassis: without wind and manual force the restoring moment about
/// each tipping line is the moment of the weights of the booms (at their centres), the platform
/// and the chassis; wind and manual force add their hand values.
#[test]
fn static_overturning_moment_equals_the_moments_of_the_masses_and_wind_and_manual_force_add_hand_values(
) {
    use crate::analysis::checks::{restoring_moments, StabilitySpec};
    use crate::analysis::loads::LoadSampler;
    let arm = Arm::seed(0, [0.0, 0.0]);
    let f0 = hold_preloads(&arm, &POSE).unwrap();
    let arm = Arm::seed(0, [f0[0], f0[1]]);
    let model = Model::compile(&arm, Formulation::Rigid).unwrap();
    let run = run(&model, &[POSE[0], POSE[1], 0.0, 0.0], 0.01, 0.01, 1e-10);
    let mut sampler = LoadSampler::new(&model, DEFAULT_SECTIONS);
    let sample = sampler.sample(&run.results, 0).clone();
    let rest = sampler.at_rest(&run.results, 0).clone();
    let calm = StabilitySpec {
        chassis_mass: 5000.0,
        chassis_centre_of_gravity: [-0.8, -1.2],
        tipping_lines: [-2.5, 2.0],
        ground_level: -2.0,
        wind_speed: 0.0,
        air_density: 1.25,
        platform_drag_area: 1.5,
        boom_drag_width: 0.4,
        manual_force: 0.0,
        manual_force_height: 1.1,
    };
    let (l1, l2) = (7.5, 8.5);
    let e = |t: f64| [t.cos(), t.sin()];
    let tip1 = [l1 * e(POSE[0])[0], l1 * e(POSE[0])[1]];
    let p = [tip1[0] + l2 * e(POSE[1])[0], tip1[1] + l2 * e(POSE[1])[1]];
    let masses = [
        (650.0, 0.5 * tip1[0]),
        (550.0, tip1[0] + 0.5 * l2 * e(POSE[1])[0]),
        (150.0, p[0]),
        (5000.0, -0.8),
    ];
    let calm_result = restoring_moments(&sample, &calm, G, true);
    let calm_rest = restoring_moments(&rest, &calm, G, false);
    for i in 0..2 {
        let (x_t, sense) = ([-2.5, 2.0][i], [-1.0, 1.0][i]);
        let hand: f64 = masses
            .iter()
            .map(|(m, x)| sense * (x - x_t) * (-m * G))
            .sum();
        // The arm rests to the solver's tolerance: its inertia is far below 1e-6 of the weights.
        let got = calm_result[i];
        assert!(
            (got - hand).abs() < 1e-6 * hand.abs(),
            "{got} against {hand}"
        );
        assert!((calm_rest[i] - hand).abs() < 1e-6 * hand.abs());
    }
    // 12.5 m/s: q = 1/2 1.25 12.5^2 = 97.65625 Pa; towards each line, 200 N outward (+X here).
    let windy = StabilitySpec {
        wind_speed: 12.5,
        manual_force: 200.0,
        ..calm
    };
    let q = 97.65625;
    let y = -2.0;
    let wind_moment = |towards: f64| -> f64 {
        let platform = -(p[1] - y) * towards * q * 1.5;
        let boom1 = -(0.5 * tip1[1] - y) * towards * q * 0.4 * tip1[1].abs();
        let boom2 = -(0.5 * (tip1[1] + p[1]) - y) * towards * q * 0.4 * (p[1] - tip1[1]).abs();
        platform + boom1 + boom2
    };
    assert!(p[0] > 0.0);
    let manual = -(p[1] + 1.1 - y) * 200.0;
    let windy_result = restoring_moments(&sample, &windy, G, true);
    for (i, sense) in [-1.0, 1.0].into_iter().enumerate() {
        let hand = sense * (wind_moment(sense) + manual);
        let got = windy_result[i] - calm_result[i];
        assert!(
            (got - hand).abs() < 1e-9 * hand.abs(),
            "{got} against {hand}"
        );
    }
    // Without the loads flag, wind and manual force are left out.
    assert_eq!(
        restoring_moments(&sample, &windy, G, false),
        restoring_moments(&sample, &calm, G, false)
    );
}

/// Point masses with rotary inertia and sprung, damped joints in `full`: the force summation
/// (which adds each point mass's m (g - a) and -J psi'' and each spring's moment at its pin)
/// balances at every pin to rounding, as the exact Lagrange equations require; without the
/// rotary inertia or the spring moment in the summation it would miss by J psi'' or tau (both
/// checked to be large here). At a section just outboard of a pin the bending moment is minus
/// the spring's moment on that boom.
#[test]
fn pins_balance_with_point_masses_rotary_inertia_and_joint_springs() {
    use crate::model::{JointLaw, PointMass};
    let mut arm = Arm::seed(4, [0.0, 0.0]);
    arm.cylinders.clear();
    arm.point_masses = vec![
        PointMass {
            boom: 0,
            abscissa: 3.3,
            mass: 150.0,
            inertia: 60.0,
        },
        PointMass {
            boom: 1,
            abscissa: 8.5,
            mass: 40.0,
            inertia: 25.0,
        },
    ];
    arm.joints = vec![
        JointLaw {
            joint: 0,
            stiffness: 3e5,
            damping: 2e3,
            reference_angle: 2.0,
        },
        JointLaw {
            joint: 1,
            stiffness: 1e5,
            damping: 1e3,
            reference_angle: -1.4,
        },
    ];
    let model = Model::compile(&arm, Formulation::Full).unwrap();
    let mut x0 = vec![0.0; 2 * model.coordinates()];
    x0[..2].copy_from_slice(&POSE);
    let run = run(&model, &x0, 0.3, 0.01, 1e-9);
    let loads = arm_loads(&model, &run.results, DEFAULT_SECTIONS);
    let (mut pin, mut peak, mut spring) = (0.0f64, 0.0f64, 0.0f64);
    for i in 1..loads.time.len() {
        let x: Vec<f64> = run.results.state(i);
        let nz = model.coordinates();
        let moments = model.joint_moments(&x[..nz], &x[nz..]);
        for (k, j) in loads.joints.iter().enumerate() {
            pin = pin.max(j.moment[i].abs());
            spring = spring.max(moments[k].3.abs());
            let base = loads
                .sections
                .iter()
                .find(|s| s.section.boom == k + 1 && s.section.abscissa == 0.0)
                .unwrap();
            assert!(
                (base.moment[i] + moments[k].3).abs() < 1e-6 * moments[k].3.abs().max(1.0),
                "boom {}: M(0) = {} vs -tau = {}",
                k + 1,
                base.moment[i],
                -moments[k].3
            );
        }
        for s in &loads.sections {
            peak = peak.max(s.moment[i].abs());
        }
    }
    assert!(spring > 1e4, "the springs must work: {spring} N m");
    // Rounding of sums of ~1e5 N m terms: 1e-9 of the peak.
    assert!(pin < 1e-9 * peak, "pin residual {pin} N m of {peak} N m");
}

/// Every number of a sample's loads, as bits.
fn sample_bits(s: &crate::analysis::loads::SampleLoads) -> Vec<u64> {
    let mut v: Vec<f64> = vec![s.time];
    v.extend(s.sections.iter().flatten());
    for j in &s.joints {
        v.extend(j.position.iter().chain(&j.force).chain([&j.moment]));
    }
    v.extend(&s.cylinder_forces);
    v.extend(s.chassis_force.iter().chain([&s.chassis_moment]));
    v.extend(s.platform_position.iter().chain(&s.platform_velocity));
    v.extend([s.tip_elastic_slope, s.tip_tangent_angle]);
    v.into_iter().map(f64::to_bits).collect()
}

/// The loads' kernel (the traced program of the loads evaluation) gives the generic code's
/// bits at every sample and at rest, on every preset: the paper, full and rigid formulations,
/// passive, stroke and hydraulic drives, and on `knuckle` a point mass with rotary inertia and a
/// damped joint. It runs at every sample once compiled (no guard hands one back).
#[test]
fn the_loads_kernel_gives_the_generic_bits_at_every_sample_of_every_preset() {
    use crate::analysis::loads::LoadSampler;
    use crate::study::presets::PRESETS;
    use crate::study::run::{quiet, run};
    for (name, _) in PRESETS {
        let mut scenario = crate::study::preset(name).unwrap();
        scenario.time.t_end = scenario.time.t_end.min(1.5);
        let outcome = run(&scenario, name, &mut quiet).unwrap();
        let (model, results) = (&outcome.model, &outcome.run.results);
        let mut generic = LoadSampler::generic(model, DEFAULT_SECTIONS);
        let mut traced = LoadSampler::new(model, DEFAULT_SECTIONS);
        // The first sample traces and starts the compile aside (or finds the machine code of
        // an earlier test); wait for it, up to 60 s.
        let mut waited = 0;
        while !traced.kernel_state().0 && waited < 6000 {
            traced.sample(results, 0);
            std::thread::sleep(std::time::Duration::from_millis(10));
            waited += 1;
        }
        let (ready, before, operations) = traced.kernel_state();
        assert!(ready, "{name}: the loads have no kernel");
        assert!(operations > 500, "{name}: {operations} operations");
        for i in 0..results.len() {
            assert_eq!(
                sample_bits(traced.sample(results, i)),
                sample_bits(generic.sample(results, i)),
                "{name}, sample {i}"
            );
        }
        for i in [0, results.len() / 2, results.len() - 1] {
            assert_eq!(
                sample_bits(traced.at_rest(results, i)),
                sample_bits(generic.at_rest(results, i)),
                "{name}, at rest {i}"
            );
        }
        let (_, after, _) = traced.kernel_state();
        assert_eq!(
            after - before,
            results.len() + 3,
            "{name}: samples the kernel ran"
        );
        eprintln!("{name}: {operations} operations, {} samples", results.len());
    }
}

/// The envelope's shortcuts (a boom whose values of a sample top none of its largest so far is
/// passed over at once; the stresses are divided out only where one could top the largest)
/// build what taking every value in turn builds, after every sample, on random samples with NaN, infinities,
/// signed zeros, subnormals, ties and values a few ulp apart, with and without a cross section.
#[test]
fn the_envelope_takes_in_a_sample_as_every_value_in_turn_would() {
    use crate::analysis::loads::{EnvelopeBuilder, JointSample, LoadSampler, SampleLoads};
    use crate::model::BoomSection;
    use rand::{Rng, SeedableRng};
    let model = Model::compile(&Arm::seed(2, [0.0, 0.0]), Formulation::Paper).unwrap();
    let sampler = LoadSampler::new(&model, DEFAULT_SECTIONS);
    let properties = [
        Some(BoomSection {
            area: 3.1e-3,
            section_modulus: 4.3e-4,
        }),
        None,
    ];
    let blank = SampleLoads {
        sections: vec![[0.0; 4]; sampler.sections().len()],
        joints: vec![JointSample::default(); model.boom_count()],
        cylinder_forces: vec![0.0; model.cylinders.len()],
        ..Default::default()
    };
    let new = || EnvelopeBuilder::new(&sampler, DEFAULT_SECTIONS, blank.clone(), &properties);
    let (mut fast, mut plain) = (new(), new());
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(20);
    // Earlier values and the largest, for ties and near ties.
    let (mut seen, mut largest) = (vec![1.0_f64], 1.0_f64);
    let mut value = |t: usize, rng: &mut rand_xoshiro::Xoshiro256PlusPlus| -> f64 {
        let sign = if rng.random::<bool>() { 1.0 } else { -1.0 };
        let earlier = if rng.random::<bool>() {
            largest
        } else {
            seen[rng.random_range(0..seen.len())]
        };
        let v = match rng.random_range(0..1000) {
            0..20 => f64::NAN,
            20..21 => sign * f64::INFINITY,
            21..70 => sign * 0.0,
            70..80 => sign * 1e-310,
            80..300 => sign * earlier,
            300..450 => sign * ulps_away(earlier, rng),
            // Growing magnitudes, so that new largest values come all along.
            _ => sign * rng.random::<f64>() * (1.0 + t as f64).powi(2),
        };
        if v.is_finite() && v != 0.0 {
            seen.push(v.abs());
            largest = largest.max(v.abs());
        }
        v
    };
    let area = properties[0].unwrap();
    let nominal = |v: &[f64; 4]| v[0].abs() / area.area + v[2].abs() / area.section_modulus;
    let first_boom = sampler.sections().iter().filter(|s| s.boom == 1).count();
    // N and M of the largest stress so far, for near ties of the stress.
    let mut stressed = [0.0; 4];
    // Infinities only late: the largest value is infinite for the rest of the run once one
    // is taken.
    for t in 0..3000 {
        let mut s = blank.clone();
        s.time = t as f64 * 1e-3;
        for v in s.sections.iter_mut().flatten() {
            *v = value(t, &mut rng);
            if t < 2500 && v.is_infinite() {
                *v = 0.5;
            }
        }
        for v in &mut s.sections[..first_boom] {
            if rng.random_range(0..20) == 0 {
                *v = [stressed[0], v[1], ulps_away(stressed[2], &mut rng), v[3]];
            }
            if nominal(v) > nominal(&stressed) {
                stressed = *v;
            }
        }
        for j in &mut s.joints {
            j.force = [value(t, &mut rng), value(t, &mut rng)];
            j.moment = value(t, &mut rng);
        }
        for f in &mut s.cylinder_forces {
            *f = value(t, &mut rng);
        }
        fast.add(&s);
        plain.add_one_at_a_time(&s);
        // After every sample: a later, larger value would hide a value passed over.
        let envelope = |b: &EnvelopeBuilder| format!("{:?}", b.clone().finish());
        assert_eq!(envelope(&fast), envelope(&plain), "after sample {t}");
    }
    let plain = plain.finish();
    // The run took in new largest values up to its end, and the stress shortcut was tried.
    let boom = &plain.booms[0];
    assert!(boom.moment_n_m.time_s > 2.0, "{:?}", boom.moment_n_m);
    assert!(boom.stress_pa.is_some_and(|s| s.time_s > 2.0), "{boom:?}");
}

/// |v| moved by 0 to 3 ulp up or down.
fn ulps_away(v: f64, rng: &mut rand_xoshiro::Xoshiro256PlusPlus) -> f64 {
    use rand::Rng;
    let (bits, ulps) = (v.abs().to_bits(), rng.random_range(0..4_u64));
    f64::from_bits(if rng.random::<bool>() {
        bits + ulps
    } else {
        bits.saturating_sub(ulps)
    })
}
