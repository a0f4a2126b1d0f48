//! Build the seed paper's arm in code as a scenario, hold it at its initial pose with the static
//! cylinder forces, run the flexible (`paper` formulation) and the rigid model for 5 s, and print
//! how far the flexible arm strays from the rigid one. Only the public API is used.
//!
//! Run with `cargo run --release -p boomdyn --example hold`.

use boomdyn::control::ControlSettings;
use boomdyn::model::{Boom, Drive, Formulation, ModeFamily, Platform};
use boomdyn::solve::SolverSettings;
use boomdyn::study::run::compare;
use boomdyn::study::scenario::{AttachmentSpec, CylinderSpec, InitialSpec, Preload, TimeSpec};
use boomdyn::study::Scenario;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // Two sine modes per boom, as in the paper (model.md, "Parameters of the paper").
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
    let on = |boom, at| AttachmentSpec {
        boom: Some(boom),
        at: Some(at),
        ground: None,
    };
    // The paper's nearly free cylinders, each pushing with the force that holds the rigid arm.
    let cylinder = |base, rod| CylinderSpec {
        base,
        rod,
        preload: Preload::Hold,
        stiffness: Some(0.03),
        damping: Some(0.05),
        piston_mass: 20.0,
        free_length: None,
        locked_stiffness: None,
        drive: Drive::Passive {},
    };
    let ground = AttachmentSpec {
        ground: Some([-0.9, -0.9]),
        ..Default::default()
    };
    let scenario = Scenario {
        name: "hold in code".into(),
        description: "the seed paper's arm held at its initial pose".into(),
        formulation: Formulation::Paper,
        gravity: 9.81,
        time: TimeSpec {
            t_end: 5.0,
            dt_out: 1e-3,
        },
        solver: SolverSettings::default(),
        platform: Platform { mass: 150.0 },
        booms: vec![boom(7.5, 650.0, 6e8), boom(8.5, 550.0, 5e8)],
        cylinders: vec![
            cylinder(ground, on(1, 1.8)),
            cylinder(on(1, 7.5 - 1.8), on(2, 0.9)),
        ],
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
    };
    let comparison = compare(&scenario, "example", &mut boomdyn::study::run::quiet)?;
    let outcome = &comparison.outcome;
    println!(
        "hold preloads: f0_1 = {:.1} N, f0_2 = {:.1} N",
        outcome.initial_forces[0], outcome.initial_forces[1]
    );
    for (label, run) in [("paper", &outcome.run), ("rigid", &outcome.ideal)] {
        if let Some(e) = &run.failure {
            return Err(format!("{label}: {e}").into());
        }
        println!(
            "{label:>6}: {} steps, {} rejected, {} rhs evaluations, {:.3} s wall",
            run.statistics.steps,
            run.statistics.rejected_steps,
            run.statistics.rhs_evaluations,
            run.wall_time
        );
    }
    let d = comparison.deviations;
    println!("max |theta2 flexible - rigid| = {:.3e} rad", d.max_theta2);
    println!("max |px flexible - rigid|     = {:.3e} m", d.max_px);
    println!("max |py flexible - rigid|     = {:.3e} m", d.max_py);
    println!("max |q1_1|                    = {:.3e} m", d.max_q1_1);
    Ok(())
}
