//! `run` and `compare`: simulations with progress bars, outputs and messages.

use crate::case::{create_dir, CaseArgs};
use anyhow::{bail, Result};
use boomdyn::analysis::compare;
use boomdyn::analysis::metrics::{motion_metrics, MotionMetrics, CAVITATION_PRESSURE};
use boomdyn::io::output::{
    write_json, write_paper_figures, write_results, CompareSummary, RunReport, RunSummary,
};
use boomdyn::model::Formulation;
use boomdyn::simulation::RunResult;
use boomdyn::study::case::{Case, Drives};
use boomdyn::study::PreparedRun;
use indicatif::{ProgressBar, ProgressStyle};
use std::time::Instant;

/// Run one formulation of a prepared case with a progress bar on a terminal.
pub fn run_case(
    prepared: &PreparedRun,
    formulation: Formulation,
    drives: Drives,
    label: &str,
) -> Result<(Case, RunResult)> {
    let case = prepared.case(formulation, drives)?;
    let t_end = prepared.grid.t_end;
    // Hidden automatically when stderr is not a terminal.
    let bar = ProgressBar::new(1000);
    bar.set_style(
        ProgressStyle::with_template("{prefix:>8} [{bar:40}] {msg} ({elapsed} / ~{duration})")
            .expect("static template")
            .progress_chars("=> "),
    );
    bar.set_prefix(label.to_string());
    let run = case.simulate(prepared.grid, &prepared.solver, &mut |t| {
        bar.set_position((1000.0 * t / t_end) as u64);
        bar.set_message(format!("t = {t:.3} s"));
    })?;
    bar.finish_and_clear();
    Ok((case, run))
}

fn print_run(label: &str, report: &RunReport) {
    let s = &report.statistics;
    eprintln!(
        "{label}: {:.3} s simulated in {:.3} s ({:.0}x real time), {} steps, {} rejected, {} rhs evaluations, {} Jacobians ({} exact J v products), {} factorizations",
        report.t_reached, report.wall_time_s, report.real_time_factor, s.steps, s.rejected_steps,
        s.rhs_evaluations, s.jacobians, s.jacobian_products, s.factorizations
    );
}

pub fn cmd_run(case: &CaseArgs, formulation: Option<Formulation>) -> Result<()> {
    let (scenario, origin) = case.scenario(formulation)?;
    let prepared = scenario.prepare(&origin)?;
    create_dir(&case.out)?;
    let name = prepared.formulation.name();
    let (setup, run) = run_case(&prepared, prepared.formulation, Drives::AsGiven, name)?;
    let (_, ideal) = run_case(&prepared, Formulation::Rigid, Drives::Ideal, "ideal")?;
    let report = RunReport::new(&run, name, setup.initial_forces.clone());
    let ideal_report = RunReport::new(&ideal, "rigid", setup.initial_forces.clone());
    let metrics = motion_metrics(&run.results, &ideal.results, setup.actuation.motion_end());
    let csv = case.out.join("timeseries.csv");
    write_results(&csv, &run.results)?;
    let summary = case.out.join("summary.json");
    write_json(
        &summary,
        &RunSummary {
            scenario: &scenario,
            run: report.clone(),
            ideal: ideal_report,
            metrics: metrics.clone(),
            shaper: setup.tuning.clone(),
        },
    )?;
    print_run(name, &report);
    print_metrics(&metrics);
    eprintln!("wrote {} and {}", csv.display(), summary.display());
    for (label, r) in [(name, &run), ("ideal", &ideal)] {
        if let Some(e) = &r.failure {
            bail!(
                "{label} run: {e}; the samples up to t = {} s are in {}",
                r.results.t_reached(),
                csv.display()
            );
        }
    }
    Ok(())
}

fn print_metrics(m: &MotionMetrics) {
    for c in &m.cylinders {
        if let Some(p) = c.min_pressure_pa.filter(|p| *p < CAVITATION_PRESSURE) {
            eprintln!(
                "warning: cylinder {} reaches {:.1} bar (gauge), below vacuum: the oil would cavitate there, which the model does not represent",
                c.cylinder,
                p / 1e5
            );
        }
    }
    let window = m.residual_window_s[1] - m.residual_window_s[0];
    if window < 0.99 * boomdyn::analysis::metrics::RESIDUAL_WINDOW {
        eprintln!(
            "warning: the residual window is only {window:.2} s long (the run ends {:.2} s after the motion): raise t_end for the full 5 s",
            window
        );
    }
    eprintln!(
        "platform vs rigid ideal path: max {:.3e} m, RMS {:.3e} m; residual vibration over [{:.2}, {:.2}] s: {:.3e} m peak to peak, {:.3e} m/s^2 peak",
        m.platform_max_deviation_m,
        m.platform_rms_deviation_m,
        m.residual_window_s[0],
        m.residual_window_s[1],
        m.residual_peak_to_peak_m,
        m.residual_peak_acceleration_m_s2
    );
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
    let (setup, flexible) = run_case(&prepared, prepared.formulation, Drives::AsGiven, name)?;
    let (_, rigid) = run_case(&prepared, Formulation::Rigid, Drives::Ideal, "rigid")?;
    let flexible_report = RunReport::new(&flexible, name, setup.initial_forces.clone());
    let rigid_report = RunReport::new(&rigid, "rigid", setup.initial_forces.clone());
    let metrics = motion_metrics(
        &flexible.results,
        &rigid.results,
        setup.actuation.motion_end(),
    );
    write_results(&case.out.join("flexible.csv"), &flexible.results)?;
    write_results(&case.out.join("rigid.csv"), &rigid.results)?;
    let figures = write_paper_figures(&case.out, &flexible.results, &rigid.results, name)?;
    let deviations = compare(&flexible.results, &rigid.results);
    let summary = CompareSummary {
        scenario: &scenario,
        flexible: flexible_report.clone(),
        rigid: rigid_report.clone(),
        deviations,
        metrics: metrics.clone(),
        shaper: setup.tuning.clone(),
        wall_time_s: start.elapsed().as_secs_f64(),
    };
    write_json(&case.out.join("summary.json"), &summary)?;
    print_run(name, &flexible_report);
    print_run("rigid", &rigid_report);
    print_metrics(&metrics);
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
