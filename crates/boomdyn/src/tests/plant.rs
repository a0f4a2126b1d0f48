//! The stepping API (`study::plant`) against whole runs: stepping in pieces equals one run,
//! inputs move the arm the way the physics says, saved states come back.

use crate::simulation::Results;
use crate::study::plant::{Parameter, Plant, PlantError};
use crate::study::run::{quiet, run};
use crate::study::{preset, Scenario};

/// The preset `name` cut to `t_end` (s).
fn scenario(name: &str, t_end: f64) -> Scenario {
    let mut s = preset(name).unwrap();
    s.time.t_end = t_end;
    s.time.dt_out = 0.01;
    s
}

/// Largest difference between the plant stepped every `h` s and the run's samples at the same
/// times, over the boom angles (rad), the cylinder lengths (m) and the platform x (m).
fn stepped_against_run(s: &Scenario, h: f64) -> f64 {
    let outcome = run(s, &s.name, &mut quiet).unwrap();
    let r: &Results = &outcome.run.results;
    let mut plant = Plant::new(s, &s.name).unwrap();
    plant.set_stop_time(s.time.t_end);
    let per_sample = (s.time.dt_out / h).round() as usize;
    let mut worst: f64 = 0.0;
    for i in 0..r.len() {
        if i > 0 {
            for _ in 0..per_sample {
                plant.step(h).unwrap();
            }
        }
        let o = plant.outputs();
        assert!(
            (o.time - r.time[i]).abs() < 1e-9,
            "{} vs {}",
            o.time,
            r.time[i]
        );
        for (b, rb) in o.booms.iter().zip(&r.booms) {
            worst = worst.max((b.angle - rb.angle[i]).abs());
        }
        for (c, rc) in o.cylinders.iter().zip(&r.cylinders) {
            worst = worst.max((c.length - rc.length[i]).abs());
        }
        worst = worst.max((o.platform.x - r.platform.x[i]).abs());
    }
    worst
}

/// With the inputs unset and the end time known, the diffsol solver kept across communication
/// points takes the very steps of one run, so 1 ms pieces of `luffing` (esdirk547) give the
/// samples of `boomdyn run` to rounding (measured 4e-14: the plant's communication times are
/// sums of steps, the run's multiples of its interval).
#[test]
fn luffing_stepped_at_1_ms_equals_one_run() {
    let worst = stepped_against_run(&scenario("luffing", 2.0), 0.001);
    assert!(worst < 1e-12, "largest difference {worst:e}");
}

/// DOP853 (`hold`, undamped booms) is restarted at every communication point: the pieces
/// differ from one run by the local errors, within the tolerance's global error (rtol 1e-6).
#[test]
fn hold_stepped_in_pieces_agrees_with_one_run_within_the_tolerance() {
    let s = scenario("hold", 0.5);
    let worst = stepped_against_run(&s, 0.005);
    assert!(worst < 1e-5, "largest difference {worst:e}");
    assert!(Plant::new(&s, "hold").unwrap().method() == "dop853");
}

/// Opening cylinder 1's valve towards the piston side (u > 0) feeds oil into chamber A: the
/// cylinder extends faster than under its position controller, and its pressure rises.
#[test]
fn a_positive_valve_command_extends_the_cylinder() {
    let s = scenario("luffing", 1.0);
    let mut held = Plant::new(&s, "luffing").unwrap();
    let mut opened = Plant::new(&s, "luffing").unwrap();
    opened.set_valve_command(0, 0.3).unwrap();
    for _ in 0..200 {
        held.step(0.001).unwrap();
        opened.step(0.001).unwrap();
    }
    let (a, b) = (held.outputs().clone(), opened.outputs().clone());
    let extension = b.cylinders[0].length - a.cylinders[0].length;
    assert!(extension > 1e-3, "extension {extension:e} m");
    assert!(b.cylinders[0].velocity > 0.0);
    assert!((b.cylinders[0].hydraulic.unwrap().spool - 0.3).abs() < 0.01);
    // and -0.3 retracts it
    let mut closed = Plant::new(&s, "luffing").unwrap();
    closed.set_valve_command(0, -0.3).unwrap();
    closed.advance_to(0.2).unwrap();
    assert!(closed.outputs().cylinders[0].length < a.cylinders[0].length - 1e-3);
}

/// A proportional controller on the valve command, changing it every 1 ms, tracks a
/// reference 5 mm longer than the start (the solver stops at every communication point then).
#[test]
fn a_proportional_loop_on_the_valve_command_tracks_a_reference() {
    let s = scenario("luffing", 3.0);
    let mut plant = Plant::new(&s, "luffing").unwrap();
    let target = plant.outputs().cylinders[0].length + 0.005;
    for _ in 0..3000 {
        let y = plant.outputs().cylinders[0].length;
        plant.set_valve_command(0, 4.0 * (target - y)).unwrap();
        plant.step(0.001).unwrap();
    }
    let error = plant.outputs().cylinders[0].length - target;
    assert!(error.abs() < 5e-4, "tracking error {error:e} m");
}

/// A state saved at 0.5 s and restored after going on to 1 s gives the same 1 s again, within
/// the tolerance (the solver starts anew at the restored point), inputs included.
#[test]
fn a_restored_state_repeats_the_same_motion() {
    let s = scenario("luffing", 1.0);
    let mut plant = Plant::new(&s, "luffing").unwrap();
    plant.advance_to(0.5).unwrap();
    let saved = plant.save();
    plant.set_valve_command(1, 0.1).unwrap();
    plant.advance_to(1.0).unwrap();
    let first = plant.outputs().clone();
    plant.restore(&saved).unwrap();
    assert_eq!(plant.time(), 0.5);
    assert_eq!(plant.input(1), None);
    plant.set_valve_command(1, 0.1).unwrap();
    plant.advance_to(1.0).unwrap();
    let again = plant.outputs().clone();
    for (a, b) in first.cylinders.iter().zip(&again.cylinders) {
        assert!(
            (a.length - b.length).abs() < 1e-6,
            "{} vs {}",
            a.length,
            b.length
        );
    }
}

/// Inputs that do not fit the drive, a missing cylinder, a non-finite value or a step back
/// are refused with the input named.
#[test]
fn wrong_inputs_are_refused_naming_the_input() {
    let s = scenario("luffing", 1.0);
    let mut plant = Plant::new(&s, "luffing").unwrap();
    let e = plant.set_reference_length(0, 2.5).unwrap_err();
    assert!(
        matches!(e, PlantError::WrongDrive { cylinder: 1, .. }),
        "{e}"
    );
    assert!(
        e.to_string().contains("cylinder[1].reference_length"),
        "{e}"
    );
    let e = plant.set_valve_command(2, 0.1).unwrap_err();
    assert!(
        matches!(
            e,
            PlantError::NoCylinder {
                cylinder: 3,
                count: 2
            }
        ),
        "{e}"
    );
    let e = plant.set_valve_command(0, f64::NAN).unwrap_err();
    assert!(
        e.to_string().contains("cylinder[1].valve_command = NaN"),
        "{e}"
    );
    assert!(matches!(
        plant.advance_to(0.0),
        Err(PlantError::Backwards { .. })
    ));
}

/// A force offset on a passive cylinder of `hold` pushes the arm: it rises (boom 1's angle
/// grows faster than without the offset) and the cylinder force grows by the offset at once.
#[test]
fn a_force_offset_pushes_a_passive_cylinder() {
    let s = scenario("hold", 0.3);
    let mut plain = Plant::new(&s, "hold").unwrap();
    let mut pushed = Plant::new(&s, "hold").unwrap();
    let f0 = pushed.outputs().cylinders[0].force;
    pushed.set_force_offset(0, 5000.0).unwrap();
    // The force includes the piston inertia, which the offset also accelerates.
    let jump = pushed.outputs().cylinders[0].force - f0;
    assert!(jump > 1000.0 && jump <= 5000.0, "force jump {jump} N");
    plain.advance_to(0.3).unwrap();
    pushed.advance_to(0.3).unwrap();
    let lengthened = pushed.outputs().cylinders[0].length - plain.outputs().cylinders[0].length;
    assert!(lengthened > 1e-4, "{lengthened:e} m");
}

/// Parameters change the scenario before a plant is built; a meaningless one is refused when
/// the plant is built, naming the field.
#[test]
fn parameters_set_the_scenario_and_bad_ones_are_refused_at_set_up() {
    let mut s = scenario("luffing", 1.0);
    let layout = Plant::new(&s, "luffing").unwrap().layout().clone();
    let names: Vec<String> = Parameter::all(&layout).iter().map(|p| p.name()).collect();
    assert_eq!(
        names,
        [
            "platform.mass",
            "boom[1].damping_ratio",
            "boom[2].damping_ratio",
            "solver.rtol",
            "cylinder[1].position_gain",
            "cylinder[2].position_gain"
        ]
    );
    assert!(Parameter::PositionGain { cylinder: 1 }.set(&mut s, 2.0));
    assert_eq!(Parameter::PositionGain { cylinder: 1 }.get(&s), Some(2.0));
    assert!(!Parameter::DampingRatio { boom: 5 }.set(&mut s, 0.1));
    assert!(Parameter::PlatformMass.set(&mut s, -1.0));
    let e = Plant::new(&s, "luffing").err().unwrap();
    assert!(e.to_string().contains("platform.mass"), "{e}");
}

/// A reference length set on a stroke drive holds the cylinder there (Baumgarte-stabilized
/// to 1e-9 m within 1 s) instead of following the manoeuvre, which moves it by centimetres.
#[test]
fn a_reference_length_holds_a_stroke_cylinder() {
    let mut s = scenario("luffing", 1.5);
    for c in &mut s.cylinders {
        c.drive = crate::model::Drive::Stroke {};
    }
    let mut free = Plant::new(&s, "stroke").unwrap();
    let mut held = Plant::new(&s, "stroke").unwrap();
    let y0 = held.outputs().cylinders[0].length;
    held.set_reference_length(0, y0 + 0.01).unwrap();
    free.advance_to(1.5).unwrap();
    held.advance_to(1.5).unwrap();
    let (f, h) = (free.outputs().clone(), held.outputs().clone());
    assert!(
        (h.cylinders[0].length - (y0 + 0.01)).abs() < 1e-9,
        "{}",
        h.cylinders[0].length
    );
    assert_eq!(h.cylinders[0].reference, Some(y0 + 0.01));
    assert!(
        (f.cylinders[0].length - y0).abs() > 0.01,
        "the manoeuvre moves it"
    );
}
