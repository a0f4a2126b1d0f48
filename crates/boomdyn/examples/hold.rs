//! Build the seed paper's arm in code, hold it at its initial pose with the static cylinder
//! forces, run the flexible (`paper` formulation) and the rigid model for 5 s, and print how far
//! the flexible arm strays from the rigid one.
//!
//! Run with `cargo run --release -p boomdyn --example hold`.

use boomdyn::analysis::{compare, hold_preloads};
use boomdyn::model::{Arm, Formulation, Model};
use boomdyn::simulation::simulate;
use boomdyn::solve::{OutputGrid, SolverSettings};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let pose = [2.09, 0.52];
    // Two sine modes per boom, as in the paper; preloads computed from the rigid statics.
    let mut arm = Arm::seed(2, [0.0, 0.0]);
    let preload = hold_preloads(&arm, &pose)?;
    for (cylinder, f0) in arm.cylinders.iter_mut().zip(&preload) {
        cylinder.law.preload = *f0;
    }
    println!(
        "hold preloads: f0_1 = {:.1} N, f0_2 = {:.1} N",
        preload[0], preload[1]
    );

    let grid = OutputGrid {
        t_end: 5.0,
        dt_out: 1e-3,
    };
    let settings = SolverSettings::default();
    let mut results = Vec::new();
    for formulation in [Formulation::Paper, Formulation::Rigid] {
        let model = Model::compile(&arm, formulation)?;
        let mut x0 = vec![0.0; 2 * model.coordinates()];
        x0[..2].copy_from_slice(&pose);
        let run = simulate(&model, &x0, grid, &settings, &mut |_| {})?;
        if let Some(e) = &run.failure {
            return Err(format!("{formulation}: {e}").into());
        }
        println!(
            "{formulation:>6}: {} steps, {} rejected, {} rhs evaluations, {:.3} s wall",
            run.statistics.steps,
            run.statistics.rejected_steps,
            run.statistics.rhs_evaluations,
            run.wall_time
        );
        results.push(run);
    }
    let d = compare(&results[0].results, &results[1].results);
    println!("max |theta2 flexible - rigid| = {:.3e} rad", d.max_theta2);
    println!("max |px flexible - rigid|     = {:.3e} m", d.max_px);
    println!("max |py flexible - rigid|     = {:.3e} m", d.max_py);
    println!("max |q1_1|                    = {:.3e} m", d.max_q1_1);
    Ok(())
}
