//! The presets of model.md (`free`, `collapse`, `hold`), the manoeuvres of drives.md
//! (`luffing`, `unfold`, `estop`), the three-section `articulating` platform, the `knuckle`
//! loader crane with its hanging load, and their commented TOML form.

use super::scenario::{
    AttachmentSpec, CylinderSpec, InitialSpec, JointSpec, PointMassSpec, Preload, Scenario,
    ScenarioError, TimeSpec,
};
use crate::control::{ControlSettings, CylinderPlan, Manoeuvre, Profile, Segment};
use crate::model::{
    Boom, BulkModulus, Drive, Formulation, HydraulicCylinder, ModeFamily, OpenLoopCommand,
    OrificeValve, Platform, Valve,
};
use crate::solve::SolverSettings;

/// Names and one-line descriptions of the presets.
pub const PRESETS: [(&str, &str); 8] = [
    (
        "free",
        "the paper's arm without cylinders falling under gravity for 1 s: total energy must stay constant; falling, it exceeds the platform speed, acceleration and residual-vibration limits on purpose",
    ),
    (
        "collapse",
        "the paper's arm with f0 = 0: nothing holds it up; 1 s; falling, it exceeds the platform speed, acceleration and residual-vibration limits on purpose",
    ),
    (
        "hold",
        "the paper's arm with f0 holding the rigid arm at rest at the initial pose; the flexible booms vibrate about it; 5 s (default); released undeflected and undamped, the booms ring at 74-80 Hz and the platform acceleration exceeds the 2 m/s^2 and residual 1 m/s^2 limits on purpose",
    ),
    (
        "luffing",
        "hydraulic drives raise boom 1 by 20 degrees in 6 s (quintic) while boom 2 keeps its absolute angle; 5 s of residual vibration after; the platform moves at up to 0.78 m/s horizontally (0.82 m/s in all), above the 0.7 m/s limit, on purpose",
    ),
    (
        "unfold",
        "hydraulic drives open boom 2 by 40 degrees in 5 s (quintic) with boom 1 held; 5 s of residual vibration after; the platform reaches 1.5 m/s vertically and 1.8 m/s horizontally, above the 0.4 and 0.7 m/s limits, on purpose",
    ),
    (
        "estop",
        "the luffing motion stopped abruptly half way (valves closed at 3.5 s); 5 s after the stop; the stop exceeds the platform speed, acceleration and residual-vibration limits on purpose",
    ),
    (
        "articulating",
        "a three-section articulating platform (5 m riser, 9 m main boom, 2.5 m jib, 230 kg basket) on three hydraulic drives with pressure-dependent oil, started at rest by the hydraulic static start: the main boom is raised 15 degrees in 6 s (quintic) while the jib keeps its absolute angle and the riser holds; 5 s of residual vibration after; the basket rises at up to 0.67 m/s, above the 0.4 m/s limit",
    ),
    (
        "knuckle",
        "a knuckle-boom loader crane (4.5 m main boom, 4 m outer boom, a 300 kg grapple and 500 kg log hanging on a free joint below the tip) on orifice valves with closed-centre overlap, started at rest by the hydraulic static start with the load hanging: starting in its static deflection, the main boom's spool is opened by an open-loop ramp to 0.2 from 1 s to 3 s, then closed; the load swings on after the stop (1.5 m peak to peak); the load exceeds the 0.4 m/s vertical speed, the acceleration and the residual-vibration limits, which are a platform's, on purpose",
    ),
];

/// The paper's arm (model.md, "Parameters of the paper") as a scenario with `preload`.
fn seed_scenario(name: &str, t_end: f64, preload: Option<Preload>) -> Scenario {
    let boom = |length, mass, bending_stiffness| Boom {
        length,
        mass,
        bending_stiffness,
        modes: 2,
        mode_family: ModeFamily::PinnedPinnedSine,
        damping_ratio: 0.0,
        correction_modes: false,
        section: None,
    };
    let cylinder = |base, rod, preload| CylinderSpec {
        base,
        rod,
        preload,
        stiffness: Some(0.03),
        damping: Some(0.05),
        piston_mass: 20.0,
        free_length: None,
        locked_stiffness: None,
        drive: Drive::Passive {},
    };
    let on = |boom, at| AttachmentSpec {
        ground: None,
        boom: Some(boom),
        at: Some(at),
    };
    let cylinders = match preload {
        None => Vec::new(),
        Some(p) => vec![
            cylinder(
                AttachmentSpec {
                    ground: Some([-0.9, -0.9]),
                    ..Default::default()
                },
                on(1, 1.8),
                p,
            ),
            cylinder(on(1, 7.5 - 1.8), on(2, 0.9), p),
        ],
    };
    Scenario {
        name: name.to_string(),
        description: PRESETS
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, d)| d.to_string())
            .unwrap_or_default(),
        formulation: Formulation::Paper,
        gravity: 9.81,
        time: TimeSpec {
            t_end,
            dt_out: 5e-4,
        },
        solver: SolverSettings::default(),
        platform: Platform { mass: 150.0 },
        booms: vec![boom(7.5, 650.0, 6e8), boom(8.5, 550.0, 5e8)],
        cylinders,
        point_masses: Vec::new(),
        joints: Vec::new(),
        initial: InitialSpec {
            theta: vec![2.09, 0.52],
            dtheta: vec![0.0, 0.0],
            q: Vec::new(),
            dq: Vec::new(),
            at_equilibrium: false,
        },
        manoeuvre: None,
        control: ControlSettings::default(),
        checks: Default::default(),
        stability: None,
    }
}

/// The lifting cylinders of the manoeuvre presets: 100 mm bore, 56 mm rod, 1 m stroke, the
/// typical valve and oil of [`crate::model::typical_hydraulics`]; cylinder 1 is closed at
/// 2.0 m (2.46 m at the seed's pose), cylinder 2 at 1.6 m (2.01 m).
fn hydraulic(closed_length: f64) -> Drive {
    let bore: f64 = 0.100;
    let rod: f64 = 0.056;
    let area = |d: f64| std::f64::consts::PI * d * d / 4.0;
    let mut h = HydraulicCylinder::typical(area(bore), area(bore) - area(rod), closed_length, 1.0);
    h.flow_feedforward = Some(true);
    Drive::Hydraulic(h)
}

/// The seed's arm on hydraulic drives, at rest in its static deflection, with 2 % structural
/// damping (welded steel booms), the `full` formulation and the joint-angle `plans` per cylinder.
fn manoeuvre_scenario(
    name: &str,
    t_end: f64,
    plans: [Vec<Segment>; 2],
    stop_time: Option<f64>,
) -> Scenario {
    let mut s = seed_scenario(name, t_end, Some(Preload::Hold));
    s.description = PRESETS
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, d)| d.to_string())
        .unwrap_or_default();
    s.formulation = Formulation::Full;
    s.time.dt_out = 2e-3;
    for b in &mut s.booms {
        b.damping_ratio = 0.02;
    }
    for (c, closed) in s.cylinders.iter_mut().zip([2.0, 1.6]) {
        c.stiffness = None;
        c.damping = None;
        c.drive = hydraulic(closed);
    }
    s.initial.at_equilibrium = true;
    s.manoeuvre = Some(Manoeuvre {
        cylinders: plans
            .into_iter()
            .map(|segments| CylinderPlan { segments })
            .collect(),
        stop_time,
    });
    s
}

/// The point at `at` (m) along boom `boom` (0-based) of a rigid arm of `lengths` (m) at the
/// absolute angles `theta` (rad), boom 1 hinged at the origin.
fn point_on(lengths: &[f64], theta: &[f64], boom: usize, at: f64) -> [f64; 2] {
    let mut p = [0.0, 0.0];
    for k in 0..boom {
        p[0] += lengths[k] * theta[k].cos();
        p[1] += lengths[k] * theta[k].sin();
    }
    [p[0] + at * theta[boom].cos(), p[1] + at * theta[boom].sin()]
}

/// One end of a preset's cylinder: a ground point (m), or a boom (1-based) and the abscissa
/// along it (m).
#[derive(Debug, Clone, Copy)]
enum End {
    Ground([f64; 2]),
    Boom(usize, f64),
}

impl End {
    fn spec(self) -> AttachmentSpec {
        match self {
            End::Ground(p) => AttachmentSpec {
                ground: Some(p),
                ..Default::default()
            },
            End::Boom(boom, at) => AttachmentSpec {
                ground: None,
                boom: Some(boom),
                at: Some(at),
            },
        }
    }

    /// The point at the pose `theta` of rigid booms of `lengths`.
    fn point(self, lengths: &[f64], theta: &[f64]) -> [f64; 2] {
        match self {
            End::Ground(p) => p,
            End::Boom(boom, at) => point_on(lengths, theta, boom - 1, at),
        }
    }
}

/// A typical hydraulic drive (`HydraulicCylinder::typical`) between `ends` of the arm at the
/// pose `theta`, of bore and rod diameters `diameters` (m), closed `margin` (m) below its
/// initial length, with a 1 m stroke.
fn sized_drive(
    lengths: &[f64],
    theta: &[f64],
    ends: [End; 2],
    diameters: [f64; 2],
    margin: f64,
) -> HydraulicCylinder {
    let [a, b] = ends.map(|e| e.point(lengths, theta));
    let length = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
    let area = |d: f64| std::f64::consts::PI * d * d / 4.0;
    let [bore, rod] = diameters;
    HydraulicCylinder::typical(
        area(bore),
        area(bore) - area(rod),
        ((length - margin) * 1e3).round() / 1e3,
        1.0,
    )
}

/// A cylinder from `base` to `rod` on the drive `h`, preloaded to hold the initial pose, with
/// a piston of `piston_mass` (kg).
fn held_cylinder(base: End, rod: End, piston_mass: f64, h: HydraulicCylinder) -> CylinderSpec {
    CylinderSpec {
        base: base.spec(),
        rod: rod.spec(),
        preload: Preload::Hold,
        stiffness: None,
        damping: None,
        piston_mass,
        free_length: None,
        locked_stiffness: None,
        drive: Drive::Hydraulic(h),
    }
}

/// The three-section articulating platform: riser, main boom and jib of welded steel boxes
/// (EI from 300x200x6, 250x200x5 and 150x150x5 mm sections), each lifted by a cylinder with a
/// proportional valve, flow feed-forward and pressure-dependent oil (1/a = 1.43e9 Pa at 0,
/// 1.48e9 Pa at 100 bar). The cylinders are sized so that the holding pressures stay near
/// 100 bar, and each is closed 0.35 m below its initial length (1 m stroke).
fn articulating() -> Scenario {
    let name = "articulating";
    let mut s = seed_scenario(name, 12.0, Some(Preload::Hold));
    s.formulation = Formulation::Full;
    s.time.dt_out = 2e-3;
    s.platform = Platform { mass: 230.0 };
    let boom = |length, mass, bending_stiffness| Boom {
        length,
        mass,
        bending_stiffness,
        modes: 2,
        mode_family: ModeFamily::PinnedPinnedSine,
        damping_ratio: 0.02,
        correction_modes: false,
        section: None,
    };
    s.booms = vec![
        boom(5.0, 900.0, 4.0e7),
        boom(9.0, 800.0, 2.5e7),
        boom(2.5, 200.0, 5.0e6),
    ];
    let theta = [1.75, 0.35, -0.3];
    s.initial.theta = theta.to_vec();
    s.initial.dtheta = vec![0.0; 3];
    s.initial.at_equilibrium = true;
    let lengths: Vec<f64> = s.booms.iter().map(|b| b.length).collect();
    let ground = End::Ground([0.9, -0.5]);
    // (base, rod, bore, rod diameter), booms 1-based.
    let cylinders = [
        (ground, End::Boom(1, 1.8), 0.125, 0.070),
        (End::Boom(1, 3.5), End::Boom(2, 1.5), 0.110, 0.063),
        (End::Boom(2, 7.8), End::Boom(3, 0.8), 0.080, 0.045),
    ];
    s.cylinders = cylinders
        .into_iter()
        .map(|(base, rod, bore, rod_diameter)| {
            let mut h = sized_drive(&lengths, &theta, [base, rod], [bore, rod_diameter], 0.35);
            h.flow_feedforward = Some(true);
            h.bulk_modulus = BulkModulus::Polynomial {
                a: 7.0e-10,
                b: -1.0e-18,
            };
            held_cylinder(base, rod, 30.0, h)
        })
        .collect();
    s.manoeuvre = Some(Manoeuvre {
        cylinders: vec![Vec::new(), turn(0.5, 15.0, 6.0), turn(0.5, -15.0, 6.0)]
            .into_iter()
            .map(|segments| CylinderPlan { segments })
            .collect(),
        stop_time: None,
    });
    s
}

/// The knuckle-boom loader crane: main boom and outer boom of steel boxes (EI 3e7 and 1.5e7
/// N m^2), each on a cylinder with a 4/3 orifice valve of 0.05 overlap (closed centre) and
/// open-loop spool commands; below the outer boom's tip a massless rigid link of 1.5 m (the
/// rotator and grapple suspension) hangs on a free pin with a little friction, and carries the
/// 300 kg grapple and a 500 kg log (one point mass of 800 kg with 60 kg m^2 about its centre).
/// The hold finds the spools and pressures that keep the crane still with the load hanging
/// straight down; the main boom's spool is then stepped open for 2 s and closed.
fn knuckle() -> Scenario {
    let name = "knuckle";
    let mut s = seed_scenario(name, 8.0, Some(Preload::Hold));
    s.formulation = Formulation::Full;
    s.time.dt_out = 2e-3;
    s.platform = Platform { mass: 0.0 };
    let boom = |length, mass, bending_stiffness, modes| Boom {
        length,
        mass,
        bending_stiffness,
        modes,
        mode_family: ModeFamily::PinnedPinnedSine,
        damping_ratio: 0.02,
        correction_modes: false,
        section: None,
    };
    s.booms = vec![
        boom(4.5, 450.0, 3.0e7, 2),
        boom(4.0, 300.0, 1.5e7, 2),
        boom(1.5, 0.0, 1.0e6, 0),
    ];
    let theta = [0.7, -0.4, -std::f64::consts::FRAC_PI_2];
    s.initial.theta = theta.to_vec();
    s.initial.dtheta = vec![0.0; 3];
    s.initial.at_equilibrium = true;
    s.point_masses = vec![PointMassSpec {
        boom: 3,
        at: 1.5,
        mass: 800.0,
        inertia: 60.0,
    }];
    s.joints = vec![JointSpec {
        joint: 3,
        stiffness: 0.0,
        damping: 200.0,
    }];
    let lengths: Vec<f64> = s.booms.iter().map(|b| b.length).collect();
    let cylinders = [
        (End::Ground([0.3, -1.2]), End::Boom(1, 1.5), 0.125, 0.070),
        (End::Boom(1, 3.2), End::Boom(2, 0.6), 0.110, 0.063),
    ];
    // Closed centre with 5 % overlap, 4e-5 m^2 (about 250 l/min at 10 MPa) fully open.
    let rising = vec![[0.05, 0.0], [1.0, 4e-5]];
    let falling = vec![[-1.0, 4e-5], [-0.05, 0.0]];
    let commands = [
        vec![[0.0, 0.0], [1.0, 0.0], [1.3, 0.2], [3.0, 0.2], [3.6, 0.0]],
        vec![[0.0, 0.0], [1.0, 0.0]],
    ];
    s.cylinders = cylinders
        .into_iter()
        .zip(commands)
        .map(|((base, rod, bore, rod_diameter), offsets)| {
            let mut h = sized_drive(&lengths, &theta, [base, rod], [bore, rod_diameter], 0.4);
            h.valve = Valve::Orifice(OrificeValve {
                discharge_coefficient: 0.7,
                oil_density: 870.0,
                pa: rising.clone(),
                at: falling.clone(),
                pb: falling.clone(),
                bt: rising.clone(),
            });
            h.command = Some(OpenLoopCommand { offsets });
            h.position_gain = None;
            h.velocity_feedforward = None;
            h.flow_feedforward = None;
            held_cylinder(base, rod, 25.0, h)
        })
        .collect();
    s.manoeuvre = None;
    s
}

/// Hold for `rest` seconds, then change the joint angle by `degrees` over `duration` (quintic).
fn turn(rest: f64, degrees: f64, duration: f64) -> Vec<Segment> {
    vec![
        Segment {
            duration: rest,
            stroke: None,
            angle: None,
            profile: Profile::Quintic,
        },
        Segment {
            duration,
            stroke: None,
            angle: Some(degrees.to_radians()),
            profile: Profile::Quintic,
        },
    ]
}

impl Scenario {
    /// The preset called `name` (see [`PRESETS`]).
    pub fn preset(name: &str) -> Result<Scenario, ScenarioError> {
        preset(name)
    }
}

/// The preset called `name`.
pub fn preset(name: &str) -> Result<Scenario, ScenarioError> {
    match name {
        "free" => Ok(seed_scenario("free", 1.0, None)),
        "collapse" => Ok(seed_scenario("collapse", 1.0, Some(Preload::Force(0.0)))),
        "hold" => Ok(seed_scenario("hold", 5.0, Some(Preload::Hold))),
        // Raising boom 1 (its tip goes up) turns it clockwise: theta1 falls by 20 degrees, and
        // boom 2 keeps its absolute angle, so the joint angle theta2 - theta1 grows by 20.
        "luffing" => Ok(manoeuvre_scenario(
            "luffing",
            12.5,
            [turn(0.5, -20.0, 6.0), turn(0.5, 20.0, 6.0)],
            None,
        )),
        "unfold" => Ok(manoeuvre_scenario(
            "unfold",
            11.5,
            [Vec::new(), turn(0.5, 40.0, 5.0)],
            None,
        )),
        "estop" => Ok(manoeuvre_scenario(
            "estop",
            8.5,
            [turn(0.5, -20.0, 6.0), turn(0.5, 20.0, 6.0)],
            Some(3.5),
        )),
        "articulating" => Ok(articulating()),
        "knuckle" => Ok(knuckle()),
        other => Err(ScenarioError::UnknownPreset {
            name: other.to_string(),
            expected: PRESETS
                .iter()
                .map(|(n, _)| format!("\"{n}\""))
                .collect::<Vec<_>>()
                .join(", "),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every preset goes to plain TOML and back to the same scenario.
    #[test]
    fn every_preset_round_trips_through_plain_toml() {
        for (name, _) in PRESETS {
            let scenario = Scenario::preset(name).unwrap();
            let text = scenario.to_toml().unwrap();
            assert_eq!(Scenario::from_toml_str(&text).unwrap(), scenario, "{name}");
        }
    }

    #[test]
    fn unknown_preset_lists_the_known_ones() {
        let e = preset("hodl").unwrap_err().to_string();
        assert!(
            e.contains("\"hodl\"") && e.contains("\"hold\"") && e.contains("\"free\""),
            "{e}"
        );
    }
}
