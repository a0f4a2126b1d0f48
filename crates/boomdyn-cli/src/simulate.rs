//! `run` and `compare`: simulations with progress bars, outputs and messages.

use crate::case::{create_dir, CaseArgs};
use anyhow::{bail, Result};
use boomdyn::analysis::compare;
use boomdyn::io::output::{
    write_json, write_paper_figures, write_timeseries, CompareSummary, RunReport, RunSummary,
};
use boomdyn::io::PreparedRun;
use boomdyn::model::{Formulation, Model};
use boomdyn::simulation::{simulate, RunResult};
use indicatif::{ProgressBar, ProgressStyle};
use std::time::Instant;

/// Run one formulation of a prepared case with a progress bar on a terminal.
pub fn run_case(
    prepared: &PreparedRun,
    formulation: Formulation,
    label: &str,
) -> Result<RunResult> {
    let model = Model::compile(&prepared.arm, formulation)?;
    let x0 = prepared.initial_state(&model);
    let t_end = prepared.grid.t_end;
    // Hidden automatically when stderr is not a terminal.
    let bar = ProgressBar::new(1000);
    bar.set_style(
        ProgressStyle::with_template("{prefix:>8} [{bar:40}] {msg} ({elapsed} / ~{duration})")
            .expect("static template")
            .progress_chars("=> "),
    );
    bar.set_prefix(label.to_string());
    let run = simulate(&model, &x0, prepared.grid, &prepared.solver, &mut |t| {
        bar.set_position((1000.0 * t / t_end) as u64);
        bar.set_message(format!("t = {t:.3} s"));
    });
    bar.finish_and_clear();
    Ok(run)
}

fn preloads(p: &PreparedRun) -> Vec<f64> {
    p.arm.cylinders.iter().map(|c| c.law.preload).collect()
}

fn print_run(label: &str, report: &RunReport) {
    let s = &report.statistics;
    eprintln!(
        "{label}: {:.3} s simulated in {:.3} s ({:.0}x real time), {} steps, {} rejected, {} rhs evaluations, {} Jacobians, {} factorizations",
        report.t_reached, report.wall_time_s, report.real_time_factor, s.steps, s.rejected_steps,
        s.rhs_evaluations, s.jacobians, s.factorizations
    );
}

pub fn cmd_run(case: &CaseArgs, formulation: Option<Formulation>) -> Result<()> {
    let (scenario, origin) = case.scenario(formulation)?;
    let prepared = scenario.prepare(&origin)?;
    create_dir(&case.out)?;
    let run = run_case(&prepared, prepared.formulation, prepared.formulation.name())?;
    let report = RunReport::new(&run, prepared.formulation.name(), preloads(&prepared));
    let csv = case.out.join("timeseries.csv");
    write_timeseries(&csv, &run.timeseries)?;
    let summary = case.out.join("summary.json");
    write_json(
        &summary,
        &RunSummary {
            scenario: &scenario,
            run: report.clone(),
        },
    )?;
    print_run(prepared.formulation.name(), &report);
    eprintln!("wrote {} and {}", csv.display(), summary.display());
    if let Some(e) = run.failure {
        bail!(
            "{e}; the samples up to t = {} s are in {}",
            report.t_reached,
            csv.display()
        );
    }
    Ok(())
}

pub fn cmd_compare(case: &CaseArgs, formulation: Option<Formulation>) -> Result<()> {
    let start = Instant::now();
    let (scenario, origin) = case.scenario(formulation)?;
    if scenario.formulation == Formulation::Rigid {
        bail!(
            "formulation = \"rigid\": compare needs a flexible formulation, \"full\" or \"paper\""
        );
    }
    if scenario.booms.iter().all(|b| b.modes == 0) {
        bail!("every boom has modes = 0: compare needs a flexible model, with modes >= 1 on at least one boom");
    }
    let prepared = scenario.prepare(&origin)?;
    create_dir(&case.out)?;
    let name = prepared.formulation.name();
    let flexible = run_case(&prepared, prepared.formulation, name)?;
    let rigid = run_case(&prepared, Formulation::Rigid, "rigid")?;
    let flexible_report = RunReport::new(&flexible, name, preloads(&prepared));
    let rigid_report = RunReport::new(&rigid, "rigid", preloads(&prepared));
    write_timeseries(&case.out.join("flexible.csv"), &flexible.timeseries)?;
    write_timeseries(&case.out.join("rigid.csv"), &rigid.timeseries)?;
    let figures = write_paper_figures(&case.out, &flexible.timeseries, &rigid.timeseries, name)?;
    let deviations = compare(&flexible.timeseries, &rigid.timeseries);
    let summary = CompareSummary {
        scenario: &scenario,
        flexible: flexible_report.clone(),
        rigid: rigid_report.clone(),
        deviations,
        wall_time_s: start.elapsed().as_secs_f64(),
    };
    write_json(&case.out.join("summary.json"), &summary)?;
    print_run(name, &flexible_report);
    print_run("rigid", &rigid_report);
    eprintln!(
        "max |theta2 flex - rigid| = {:.3e} rad, max |px flex - rigid| = {:.3e} m, max |py flex - rigid| = {:.3e} m, max |q1_1| = {:.3e} m",
        deviations.max_theta2, deviations.max_px, deviations.max_py, deviations.max_q1_1
    );
    eprintln!(
        "wrote flexible.csv, rigid.csv, summary.json and {} figures (PNG and SVG) to {}",
        figures.len(),
        case.out.display()
    );
    for (label, run) in [(name, &flexible), ("rigid", &rigid)] {
        if let Some(e) = &run.failure {
            bail!("{label} run: {e}; the samples up to then are written");
        }
    }
    Ok(())
}
