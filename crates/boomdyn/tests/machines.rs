//! Machines described in the scenario file: point masses, massless rigid links and free joints,
//! through the public API (parse, validate, static start, run).

use boomdyn::study::run::{quiet, run};
use boomdyn::study::Scenario;
use std::f64::consts::FRAC_PI_2;

/// A luffing boom held by one cylinder, with a massless rigid link hanging from its tip on a
/// free pin and a payload at the link's end: a crane hook in miniature.
const HANGING: &str = r#"
name = "hanging"
formulation = "full"
gravity = 9.81
time = { t_end = 1.0, dt_out = 0.01 }
solver = { method = "dop853", rtol = 1e-10, atol = 1e-12 }
platform = { mass = 0.0 }

[[booms]]
length = 6.0
mass = 400.0
bending_stiffness = 4e7
modes = 2

[[booms]]
length = 2.5
mass = 0.0
bending_stiffness = 1e6
modes = 0

[[cylinders]]
base = { ground = [0.8, -0.6] }
rod = { boom = 1, at = 2.0 }
preload = "hold"
stiffness = 0.0
damping = 0.0
piston_mass = 0.0

[[point_masses]]
boom = 2
at = 2.5
mass = 300.0

[[point_masses]]
boom = 1
at = 5.0
mass = 80.0
inertia = 15.0

[initial]
theta = [0.6, -1.2]
dtheta = [0.0, 0.0]
"#;

fn scenario(text: &str) -> Scenario {
    Scenario::from_toml(text, "test").unwrap_or_else(|e| panic!("{e}"))
}

/// The hold moves the free link to where it hangs: straight down (its mass is on its chord),
/// and the run then stays at rest: the hold preload and the hanging pose balance gravity.
#[test]
fn a_free_link_hangs_straight_down_under_the_hold_and_stays_at_rest() {
    let s = scenario(HANGING);
    let outcome = run(&s, "hanging", &mut quiet).unwrap();
    let r = &outcome.run.results;
    assert!(outcome.run.failure.is_none(), "{:?}", outcome.run.failure);
    let theta2 = &r.booms[1].angle;
    assert!(
        (theta2[0] + FRAC_PI_2).abs() < 1e-10,
        "theta2(0) = {}",
        theta2[0]
    );
    // At rest in the static deflection? The run starts undeflected (q = 0, no at_equilibrium),
    // so the elastic boom rings, but the link's mean angle stays down and the luffing angle
    // stays put to the boom's deflection (mm over 6 m).
    let drift = r.booms[0]
        .angle
        .iter()
        .map(|a| (a - 0.6).abs())
        .fold(0.0, f64::max);
    assert!(drift < 2e-3, "theta1 moved {drift} rad");
}

/// With `at_equilibrium` the elastic boom starts in its static deflection with the link
/// hanging: nothing moves (accelerations from the run's first samples stay at solver noise).
#[test]
fn at_equilibrium_with_a_free_link_starts_at_rest() {
    let mut s = scenario(HANGING);
    s.initial.at_equilibrium = true;
    let outcome = run(&s, "hanging", &mut quiet).unwrap();
    assert!(outcome.run.failure.is_none(), "{:?}", outcome.run.failure);
    let r = &outcome.run.results;
    let moved = |v: &[f64]| v.iter().map(|a| (a - v[0]).abs()).fold(0.0, f64::max);
    // A static deflection of millimetres solved to 1e-10 of the loads: motions of 1e-9.
    for (k, b) in r.booms.iter().enumerate() {
        assert!(
            moved(&b.angle) < 1e-8,
            "theta{} moved {}",
            k + 1,
            moved(&b.angle)
        );
    }
    assert!((r.booms[1].angle[0] + FRAC_PI_2).abs() < 1e-6);
}

/// A rotational spring at the free joint holds the link off the vertical: the static start
/// finds the balance k (r - r0) = -M g d cos(theta2) about the pin, solved here by bisection.
#[test]
fn a_joint_spring_holds_the_link_where_spring_and_gravity_balance() {
    let k = 2.0e4;
    let text = format!("{HANGING}\n[[joints]]\njoint = 2\nstiffness = {k}\n");
    let s = scenario(&text);
    let outcome = run(&s, "spring", &mut quiet).unwrap();
    let theta2 = outcome.run.results.booms[1].angle[0];
    // The spring is relaxed at the given relative angle -1.2 - 0.6 = -1.8 rad.
    let (m, g, d, theta1, r0) = (300.0, 9.81, 2.5, 0.6, -1.8);
    let balance = |t: f64| -k * (t - theta1 - r0) - m * g * d * t.cos();
    let (mut lo, mut hi) = (-FRAC_PI_2 - 0.5, -1.2);
    assert!(balance(lo) > 0.0 && balance(hi) < 0.0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if balance(mid) > 0.0 {
            lo = mid
        } else {
            hi = mid
        }
    }
    assert!(
        (theta2 - lo).abs() < 1e-9,
        "theta2 = {theta2}, balance at {lo}"
    );
}

/// Errors name their field.
#[test]
fn point_masses_and_joints_are_refused_by_field() {
    let cases = [
        (
            "boom = 2\nat = 2.5",
            "boom = 3\nat = 2.5",
            "point_masses[1].boom",
        ),
        (
            "boom = 2\nat = 2.5",
            "boom = 2\nat = 2.6",
            "point_masses[1].at",
        ),
        ("mass = 300.0", "mass = -1.0", "point_masses[1].mass"),
        (
            "inertia = 15.0",
            "inertia = -15.0",
            "point_masses[2].inertia",
        ),
    ];
    for (from, to, field) in cases {
        let text = HANGING.replacen(from, to, 1);
        assert_ne!(text, HANGING, "{from}");
        let e = scenario(&text).validate("t").unwrap_err().to_string();
        assert!(e.contains(field), "{field}: {e}");
    }
    let joint = format!("{HANGING}\n[[joints]]\njoint = 3\n");
    let e = scenario(&joint).validate("t").unwrap_err().to_string();
    assert!(e.contains("joints[1].joint"), "{e}");
    let joint = format!("{HANGING}\n[[joints]]\njoint = 2\ndamping = -1.0\n");
    let e = scenario(&joint).validate("t").unwrap_err().to_string();
    assert!(e.contains("joints[1].damping"), "{e}");
    // Without the payload the massless link has nothing to move.
    let bare = HANGING.replacen("mass = 300.0", "mass = 0.0", 1);
    let e = scenario(&bare).validate("t").unwrap_err().to_string();
    assert!(e.contains("booms[2].mass") && e.contains("singular"), "{e}");
}

/// The modal analysis holds the driven joints and lets the free link hang: its lowest mode is
/// the load's pendulum, sqrt(m g d / I_O) / (2 pi) with I_O = m d^2 + J = 0.4004 Hz here, and its
/// damping ratio that of the joint damper, c / (2 sqrt(m g d I_O)). The crane above the pin
/// moves a little with the load (the two nearest modes are 4 and 24 times higher), which shifts
/// both by well under 2 %.
#[test]
fn the_free_links_pendulum_is_the_lowest_mode_with_its_damper_s_damping() {
    use boomdyn::analysis::CylinderModel;
    let (m, j, d, g, c): (f64, f64, f64, f64, f64) = (800.0, 60.0, 1.5, 9.81, 200.0);
    let s = Scenario::preset("knuckle").unwrap();
    let analysis =
        boomdyn::study::modes::modes(&s, "knuckle", None, CylinderModel::Locked).unwrap();
    let first = &analysis.modes[0];
    let io = m * d * d + j;
    let f = (m * g * d / io).sqrt() / (2.0 * std::f64::consts::PI);
    let zeta = c / (2.0 * (m * g * d * io).sqrt());
    let found = first.frequency_hz.unwrap();
    assert!((found / f - 1.0).abs() < 0.02, "{found} Hz against {f} Hz");
    assert!(
        (first.damping_ratio / zeta - 1.0).abs() < 0.02,
        "{} against {zeta}",
        first.damping_ratio
    );
}
