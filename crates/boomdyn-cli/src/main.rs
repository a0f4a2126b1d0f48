//! `boomdyn`: the command-line tool. Argument parsing, progress and messages only; the work is
//! done by the `boomdyn` library.

use anyhow::{bail, Context, Result};
use boomdyn::analysis::compare;
use boomdyn::io::output::{
    write_json, write_paper_figures, write_timeseries, CompareSummary, RunReport, RunSummary,
};
use boomdyn::io::{preset, PreparedRun, Scenario, PRESETS};
use boomdyn::model::{Formulation, Model};
use boomdyn::simulation::{simulate, RunResult};
use boomdyn::solve::Method;
use clap::{Args, Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

#[derive(Parser)]
#[command(
    name = "boomdyn",
    version,
    about = "Flexible multibody dynamics of articulated booms"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Simulate one case; writes DIR/timeseries.csv and DIR/summary.json.
    Run {
        #[command(flatten)]
        case: CaseArgs,
        /// Equations: full, paper or rigid (default: the scenario's).
        #[arg(long)]
        formulation: Option<Formulation>,
    },
    /// Run the flexible and the rigid model of one case and draw the paper's Figs. 3-6.
    Compare {
        #[command(flatten)]
        case: CaseArgs,
        /// Flexible equations: full or paper (default: the scenario's, paper for the presets).
        #[arg(long)]
        formulation: Option<Formulation>,
    },
    /// Print M(z), f(z, z'), the cylinder lengths and Jacobians and the energy at one state as
    /// JSON (for independent checks of the equations).
    Eval {
        /// Scenario file (TOML).
        scenario: Option<PathBuf>,
        /// Preset instead of a file (default: hold).
        #[arg(long, conflicts_with = "scenario")]
        preset: Option<String>,
        /// Equations: full, paper or rigid (default: the scenario's).
        #[arg(long)]
        formulation: Option<Formulation>,
        /// Ritz modes per boom, for every boom.
        #[arg(long)]
        modes: Option<usize>,
        /// The state [z, z'] as comma-separated numbers (default: the scenario's initial state).
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        state: Option<Vec<f64>>,
    },
    /// List the presets.
    Presets,
    /// Print a preset as a complete, commented TOML scenario.
    Config {
        /// Preset name (see `boomdyn presets`).
        #[arg(long, default_value = "hold")]
        preset: String,
    },
}

#[derive(Args)]
struct CaseArgs {
    /// Scenario file (TOML); see `boomdyn config`.
    scenario: Option<PathBuf>,
    /// Preset to run instead of a file (default: hold).
    #[arg(long, conflicts_with = "scenario")]
    preset: Option<String>,
    /// Ritz modes per boom, for every boom.
    #[arg(long)]
    modes: Option<usize>,
    /// End time (s).
    #[arg(long)]
    t_end: Option<f64>,
    /// Output interval (s).
    #[arg(long)]
    dt_out: Option<f64>,
    /// Relative tolerance.
    #[arg(long)]
    rtol: Option<f64>,
    /// Absolute tolerance.
    #[arg(long)]
    atol: Option<f64>,
    /// Integration method: bdf, esdirk34, tr-bdf2 or tsit45.
    #[arg(long)]
    method: Option<Method>,
    /// Output folder.
    #[arg(long, default_value = "out")]
    out: PathBuf,
}

impl CaseArgs {
    /// The scenario with the command-line overrides applied, and its origin for messages.
    fn scenario(&self, formulation: Option<Formulation>) -> Result<(Scenario, String)> {
        let (mut s, origin) = match (&self.scenario, &self.preset) {
            (Some(path), _) => (Scenario::from_file(path)?, path.display().to_string()),
            (None, name) => {
                let name = name.as_deref().unwrap_or("hold");
                (preset(name)?, format!("preset \"{name}\""))
            }
        };
        if let Some(f) = formulation {
            s.formulation = f;
        }
        if let Some(n) = self.modes {
            s.set_modes(n);
        }
        if let Some(t) = self.t_end {
            s.time.t_end = t;
        }
        if let Some(dt) = self.dt_out {
            s.time.dt_out = dt;
        }
        if let Some(r) = self.rtol {
            s.solver.rtol = r;
        }
        if let Some(a) = self.atol {
            s.solver.atol = a;
        }
        if let Some(m) = self.method {
            s.solver.method = m;
        }
        Ok((s, origin))
    }
}

/// Run one formulation of a prepared case with a progress bar on a terminal.
fn run_case(prepared: &PreparedRun, formulation: Formulation, label: &str) -> Result<RunResult> {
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

fn create_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("cannot create output folder {}", dir.display()))
}

fn print_run(label: &str, report: &RunReport) {
    let s = &report.statistics;
    eprintln!(
        "{label}: {:.3} s simulated in {:.3} s ({:.0}x real time), {} steps, {} rejected, {} rhs evaluations, {} Jacobians, {} factorizations",
        report.t_reached, report.wall_time_s, report.real_time_factor, s.steps, s.rejected_steps,
        s.rhs_evaluations, s.jacobians, s.factorizations
    );
}

fn cmd_run(case: &CaseArgs, formulation: Option<Formulation>) -> Result<()> {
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

fn cmd_compare(case: &CaseArgs, formulation: Option<Formulation>) -> Result<()> {
    let start = Instant::now();
    let (scenario, origin) = case.scenario(formulation)?;
    if scenario.formulation == Formulation::Rigid {
        bail!(
            "formulation = \"rigid\": compare needs a flexible formulation, \"full\" or \"paper\""
        );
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

fn cmd_eval(
    scenario: &Option<PathBuf>,
    preset_name: &Option<String>,
    formulation: Option<Formulation>,
    modes: Option<usize>,
    state: Option<&[f64]>,
) -> Result<()> {
    let case = CaseArgs {
        scenario: scenario.clone(),
        preset: preset_name.clone(),
        modes,
        t_end: None,
        dt_out: None,
        rtol: None,
        atol: None,
        method: None,
        out: PathBuf::new(),
    };
    let (scenario, origin) = case.scenario(formulation)?;
    let prepared = scenario.prepare(&origin)?;
    let model = Model::compile(&prepared.arm, prepared.formulation)?;
    let nz = model.coordinates();
    let x = match state {
        Some(x) if x.len() == 2 * nz => x.to_vec(),
        Some(x) => bail!(
            "--state has {} numbers: expected {} (z then z' for coordinates {})",
            x.len(),
            2 * nz,
            model.coordinate_names().join(", ")
        ),
        None => prepared.initial_state(&model),
    };
    if let Some(i) = x.iter().position(|v| !v.is_finite()) {
        bail!(
            "--state entry {} = {}: expected a finite number",
            i + 1,
            x[i]
        );
    }
    let evaluation = model.evaluate(&x[..nz], &x[nz..]);
    println!("{}", serde_json::to_string_pretty(&evaluation)?);
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Run { case, formulation } => cmd_run(case, *formulation),
        Command::Compare { case, formulation } => cmd_compare(case, *formulation),
        Command::Eval {
            scenario,
            preset,
            formulation,
            modes,
            state,
        } => cmd_eval(scenario, preset, *formulation, *modes, state.as_deref()),
        Command::Presets => {
            for (name, description) in PRESETS {
                println!("{name:<9} {description}");
            }
            Ok(())
        }
        Command::Config { preset: name } => preset(name)
            .map(|s| print!("{}", s.to_commented_toml()))
            .map_err(Into::into),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // Library errors already carry their causes in their message; print a cause only
            // when it adds something (as for file-system errors with context).
            let mut shown = e.to_string();
            eprintln!("error: {shown}");
            for cause in e.chain().skip(1) {
                let text = cause.to_string();
                if !shown.contains(&text) {
                    eprintln!("  caused by: {text}");
                    shown = text;
                }
            }
            ExitCode::FAILURE
        }
    }
}
