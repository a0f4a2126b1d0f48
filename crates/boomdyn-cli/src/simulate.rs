//! `run` and `compare`: simulations with progress bars, outputs and messages.

use crate::case::{create_dir, AnimationArgs, CaseArgs, CheckArgs};
use anyhow::{bail, Result};
use boomdyn::analysis::metrics::MotionMetrics;
use boomdyn::io::output::{
    write_json, write_loads, write_paper_figures, write_results, CompareSummary, RunReport,
    RunSummary,
};
use boomdyn::io::report::Report;
use boomdyn::study::run::RunOutcome;
use boomdyn::study::run::{comparable, compare_set_up, Comparison, SetUp, Stage};
use indicatif::{ProgressBar, ProgressStyle};
use std::ops::ControlFlow;
use std::time::Instant;

/// Everything `run` writes into its folder.
const RUN_OUTPUTS: &[&str] = &["timeseries.csv", "loads.csv", "summary.json", "report.html"];

/// Everything `compare` writes into its folder.
const COMPARE_OUTPUTS: &[&str] = &[
    "flexible.csv",
    "rigid.csv",
    "loads.csv",
    "summary.json",
    "fig3_theta2.png",
    "fig3_theta2.svg",
    "fig4_px.png",
    "fig4_px.svg",
    "fig5_q11.png",
    "fig5_q11.svg",
    "fig6_dtheta2.png",
    "fig6_dtheta2.svg",
    "report.html",
];

/// Progress bars on a terminal, one per stage of a run, labelled `labels[stage]`.
struct Bars {
    t_end: f64,
    labels: [String; 2],
    current: Option<(Stage, ProgressBar)>,
    /// The time at which an interruption stopped the run (s).
    stopped_at: Option<f64>,
}

impl Bars {
    fn new(t_end: f64, run: &str, ideal: &str) -> Bars {
        // Ctrl-C stops the simulation at a sample; what was computed is written.
        crate::interrupt::stop_gracefully();
        Bars {
            t_end,
            labels: [run.to_string(), ideal.to_string()],
            current: None,
            stopped_at: None,
        }
    }

    fn update(&mut self, stage: Stage, t: f64) -> ControlFlow<()> {
        // Interrupted: the run stops where it is, its ideal twin at the same time (so that
        // the comparison covers the same span).
        if crate::interrupt::requested() {
            let at = *self.stopped_at.get_or_insert(t);
            if stage == Stage::Run || t >= at {
                return ControlFlow::Break(());
            }
        }
        if self.current.as_ref().is_none_or(|(s, _)| *s != stage) {
            if let Some((_, bar)) = self.current.take() {
                bar.finish_and_clear();
            }
            // Hidden automatically when stderr is not a terminal.
            let bar = ProgressBar::new(1000);
            bar.set_style(
                ProgressStyle::with_template(
                    "{prefix:>8} [{bar:40}] {msg} ({elapsed} / ~{duration})",
                )
                .expect("static template")
                .progress_chars("=> "),
            );
            let label = match stage {
                Stage::Run => &self.labels[0],
                Stage::Ideal => &self.labels[1],
            };
            bar.set_prefix(label.clone());
            self.current = Some((stage, bar));
        }
        if let Some((_, bar)) = &self.current {
            bar.set_position((1000.0 * t / self.t_end) as u64);
            bar.set_message(format!("t = {t:.3} s"));
        }
        ControlFlow::Continue(())
    }

    fn finish(&mut self) {
        if let Some((_, bar)) = self.current.take() {
            bar.finish_and_clear();
        }
        // No sample is left to stop at: a signal from here on exits at once.
        crate::interrupt::stop_at_once();
    }
}

fn print_run(label: &str, report: &RunReport) {
    let s = &report.statistics;
    eprintln!(
        "{label}: {:.3} s simulated in {:.3} s ({:.0}x real time), {} steps, {} rejected, {} rhs evaluations, {} Jacobians ({} exact J v products), {} factorizations",
        report.t_reached, report.wall_time_s, report.real_time_factor, s.steps, s.rejected_steps,
        s.rhs_evaluations, s.jacobians, s.jacobian_products, s.factorizations
    );
    if let Some(t) = s.stiff_at {
        eprintln!(
            "warning: {label}: from t = {t:.3e} s the {} step size was held by stability, not accuracy (the problem is stiff): method = \"bdf\" or \"esdirk547\" is likely faster",
            report.method
        );
    }
}

/// Write the page of `report` into `dir` and the GIF asked for, as `animation` says; says
/// what it wrote.
fn write_report(report: Report, dir: &std::path::Path, animation: &AnimationArgs) -> Result<()> {
    if !animation.report.no_report {
        let path = report.write(dir)?;
        eprintln!("wrote {}", path.display());
    }
    if let Some(gif) = &animation.gif {
        report.write_gif(gif)?;
        eprintln!("wrote {}", gif.display());
    }
    Ok(())
}

/// The design checks as a table and the load envelope, one line per boom and pin.
fn print_checks(outcome: &RunOutcome) {
    let e = &outcome.envelope;
    for b in &e.booms {
        let m = &b.moment_n_m;
        let stress = b
            .stress_pa
            .map(|s| format!(", nominal stress {:.1} MPa", s.value / 1e6))
            .unwrap_or_default();
        eprintln!(
            "boom {}: max |M| {:.4e} N m at x = {:.3} m, t = {:.3} s (static {:.4e} N m, dynamic factor {:.3}), max |V| {:.4e} N, max |N| {:.4e} N{stress}",
            b.boom, m.value, b.moment_abscissa_m, m.time_s, m.static_value, m.dynamic_factor,
            b.shear_n.value, b.axial_n.value
        );
    }
    let pins: Vec<String> = e
        .pins
        .iter()
        .map(|p| {
            format!(
                "{} {:.4e} N (x{:.3})",
                p.pin, p.force_n.value, p.force_n.dynamic_factor
            )
        })
        .collect();
    eprintln!("pin forces: {}", pins.join(", "));
    eprintln!(
        "{:<28} {:>12} {:>12} {:<6} {:>9}  result",
        "design check", "value", "limit", "unit", "at t (s)"
    );
    for c in &outcome.checks {
        let at = c.time_s.map(|t| format!("{t:.3}")).unwrap_or_default();
        eprintln!(
            "{:<28} {:>12.4e} {:>12.4e} {:<6} {:>9}  {}",
            c.name.as_str(),
            c.value,
            c.limit,
            c.unit,
            at,
            if c.passed { "passed" } else { "FAILED" }
        );
    }
}

/// With `--strict`, an error naming the failed checks (after every output is written).
fn strict(outcome: &RunOutcome, checks: &CheckArgs) -> Result<()> {
    let failed: Vec<&str> = outcome.failed_checks().map(|c| c.name.as_str()).collect();
    if checks.strict && !failed.is_empty() {
        bail!(
            "--strict: {} design check(s) failed: {}",
            failed.len(),
            failed.join(", ")
        );
    }
    Ok(())
}

pub fn cmd_run(case: &CaseArgs, animation: &AnimationArgs, checks: &CheckArgs) -> Result<()> {
    let (scenario, origin) = case.scenario("hold")?;
    let name = scenario.formulation.name();
    // A refused scenario writes nothing; the folder is made before the runs, so that one that
    // cannot be made is said before any time is spent.
    let set_up = SetUp::new(&scenario, &origin)?;
    let outputs = create_dir(case.out(), "run", RUN_OUTPUTS, animation.gif.as_deref())?;
    let mut bars = Bars::new(scenario.time.t_end, name, "ideal");
    let outcome = set_up.run(&mut |stage, t| bars.update(stage, t));
    bars.finish();
    let outcome = outcome?;
    let forces = &outcome.initial_forces;
    let report = RunReport::new(&outcome.run, name, forces.clone())
        .with_hydraulic_start(&outcome.hydraulic_start);
    let ideal_report = RunReport::new(&outcome.ideal, "rigid", forces.clone());
    let csv = case.out().join("timeseries.csv");
    let loads_csv = case.out().join("loads.csv");
    let summary = case.out().join("summary.json");
    let run_summary = RunSummary {
        scenario: &scenario,
        run: report.clone(),
        ideal: ideal_report,
        metrics: outcome.metrics.clone(),
        shaper: outcome.shaper.clone(),
        checks: outcome.checks.clone(),
        loads: outcome.envelope.clone(),
        stability: outcome.stability.clone(),
    };
    // The page is drawn on a second core while the CSV is formatted; it is written after the
    // other outputs, so that a report that cannot be made loses none of them.
    // loads.csv, the largest file, is formatted on a core of its own.
    let ((written, loads_written), page) = rayon::join(
        || {
            rayon::join(
                || -> Result<()> {
                    write_results(&csv, &outcome.run.results)?;
                    write_json(&summary, &run_summary)?;
                    Ok(())
                },
                || -> Result<()> {
                    if !checks.no_loads {
                        write_loads(
                            &loads_csv,
                            &outcome.model,
                            &outcome.run.results,
                            scenario.stability.as_ref(),
                        )?;
                    }
                    Ok(())
                },
            )
        },
        || animation.wanted().then(|| Report::run(&outcome, &origin)),
    );
    written?;
    loads_written?;
    print_run(name, &report);
    print_metrics(&outcome.metrics);
    print_checks(&outcome);
    if checks.no_loads {
        eprintln!("wrote {} and {}", csv.display(), summary.display());
    } else {
        eprintln!(
            "wrote {}, {} and {}",
            csv.display(),
            loads_csv.display(),
            summary.display()
        );
    }
    if let Some(page) = page {
        write_report(page?.with_summary(&run_summary)?, case.out(), animation)?;
    }
    outputs.complete()?;
    for (label, r) in [(name, &outcome.run), ("ideal", &outcome.ideal)] {
        if let Some(e) = &r.failure {
            bail!(
                "{label} run: {e}; the samples up to t = {} s are in {}",
                r.results.t_reached(),
                csv.display()
            );
        }
    }
    strict(&outcome, checks)
}

fn print_metrics(m: &MotionMetrics) {
    for w in m.warnings() {
        eprintln!("warning: {w}");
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

pub fn cmd_compare(case: &CaseArgs, animation: &AnimationArgs, checks: &CheckArgs) -> Result<()> {
    let start = Instant::now();
    let (scenario, origin) = case.scenario("hold")?;
    let name = scenario.formulation.name();
    comparable(&scenario)?;
    let set_up = SetUp::new(&scenario, &origin)?;
    let outputs = create_dir(
        case.out(),
        "compare",
        COMPARE_OUTPUTS,
        animation.gif.as_deref(),
    )?;
    let mut bars = Bars::new(scenario.time.t_end, name, "rigid");
    let comparison = compare_set_up(set_up, &mut |stage, t| bars.update(stage, t));
    bars.finish();
    let comparison = comparison?;
    let Comparison {
        outcome,
        deviations,
    } = &comparison;
    let deviations = *deviations;
    let (flexible, rigid) = (&outcome.run, &outcome.ideal);
    let forces = &outcome.initial_forces;
    let flexible_report = RunReport::new(flexible, name, forces.clone())
        .with_hydraulic_start(&outcome.hydraulic_start);
    let rigid_report = RunReport::new(rigid, "rigid", forces.clone());
    // The page is drawn on a second core while the files are written (see cmd_run).
    let (figures, page) = rayon::join(
        || -> Result<Vec<std::path::PathBuf>> {
            write_results(&case.out().join("flexible.csv"), &flexible.results)?;
            write_results(&case.out().join("rigid.csv"), &rigid.results)?;
            if !checks.no_loads {
                write_loads(
                    &case.out().join("loads.csv"),
                    &outcome.model,
                    &flexible.results,
                    scenario.stability.as_ref(),
                )?;
            }
            Ok(write_paper_figures(
                case.out(),
                &flexible.results,
                &rigid.results,
                name,
            )?)
        },
        || {
            animation
                .wanted()
                .then(|| Report::compare(&comparison, &origin))
        },
    );
    let figures = figures?;
    let summary = CompareSummary {
        scenario: &scenario,
        flexible: flexible_report.clone(),
        rigid: rigid_report.clone(),
        deviations,
        metrics: outcome.metrics.clone(),
        shaper: outcome.shaper.clone(),
        checks: outcome.checks.clone(),
        loads: outcome.envelope.clone(),
        stability: outcome.stability.clone(),
        wall_time_s: start.elapsed().as_secs_f64(),
    };
    write_json(&case.out().join("summary.json"), &summary)?;
    print_run(name, &flexible_report);
    print_run("rigid", &rigid_report);
    print_metrics(&outcome.metrics);
    print_checks(outcome);
    eprintln!(
        "max |theta2 flex - rigid| = {:.3e} rad, max |px flex - rigid| = {:.3e} m, max |py flex - rigid| = {:.3e} m, max |q1_1| = {:.3e} m",
        deviations.max_theta2, deviations.max_px, deviations.max_py, deviations.max_q1_1
    );
    eprintln!(
        "wrote flexible.csv, rigid.csv, {}summary.json and {} figures (PNG and SVG) to {}",
        if checks.no_loads { "" } else { "loads.csv, " },
        figures.len(),
        case.out().display()
    );
    if let Some(page) = page {
        let svgs: Vec<_> = figures.iter().map(|f| f.with_extension("svg")).collect();
        let page = page?.with_summary(&summary)?.with_figure_files(&svgs)?;
        write_report(page, case.out(), animation)?;
    }
    outputs.complete()?;
    for (label, run) in [(name, flexible), ("rigid", rigid)] {
        if let Some(e) = &run.failure {
            bail!("{label} run: {e}; the samples up to then are written");
        }
    }
    strict(outcome, checks)
}
