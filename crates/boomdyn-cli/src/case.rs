//! Arguments that select a case (scenario file or preset) and override its settings, declared
//! once and flattened into every command that takes them.

use anyhow::{Context, Result};
use boomdyn::control::{Compensation, ShaperChoice};
use boomdyn::io::read_scenario;
use boomdyn::model::Formulation;
use boomdyn::solve::Method;
use boomdyn::study::{Overrides, Scenario};
use clap::Args;
use std::path::{Path, PathBuf};

/// Where the scenario comes from, and its formulation.
#[derive(Args, Clone, Default)]
pub struct ScenarioArgs {
    /// Scenario file (TOML); see `boomdyn config`.
    pub scenario: Option<PathBuf>,
    /// Preset to run instead of a file (default: hold; luffing for `control`).
    #[arg(long, conflicts_with = "scenario")]
    pub preset: Option<String>,
    /// Equations: full, paper or rigid (default: the scenario's).
    #[arg(long)]
    pub formulation: Option<Formulation>,
}

/// Overrides of the arm's modes.
#[derive(Args, Clone, Default)]
pub struct ModelArgs {
    /// Ritz modes per boom, for every boom.
    #[arg(long)]
    pub modes: Option<usize>,
    /// Structural damping ratio of every mode of every boom (0 in the paper).
    #[arg(long, allow_hyphen_values = true)]
    pub damping_ratio: Option<f64>,
}

/// Overrides of the time span, the solver and the input shaper.
#[derive(Args, Clone, Default)]
pub struct RunArgs {
    /// End time (s).
    #[arg(long, allow_hyphen_values = true)]
    pub t_end: Option<f64>,
    /// Output interval (s).
    #[arg(long, allow_hyphen_values = true)]
    pub dt_out: Option<f64>,
    /// Relative tolerance.
    #[arg(long, allow_hyphen_values = true)]
    pub rtol: Option<f64>,
    /// Absolute tolerance.
    #[arg(long, allow_hyphen_values = true)]
    pub atol: Option<f64>,
    /// Integration method: auto (default), bdf, esdirk34, esdirk547, tr-bdf2, dop853 or tsit45.
    #[arg(long)]
    pub method: Option<Method>,
    /// Input shaper of the manoeuvre: none, zv, zvd or ei.
    #[arg(long)]
    pub shaper: Option<ShaperChoice>,
    /// Lowest modes the shaper cancels.
    #[arg(long)]
    pub shaped_modes: Option<usize>,
    /// Deflection compensation of the references: none, static or dynamic.
    #[arg(long)]
    pub compensation: Option<Compensation>,
    /// Wall-time limit of each integration (s): a run that takes longer stops like a max_steps
    /// failure, its samples up to then kept.
    #[arg(long, allow_hyphen_values = true)]
    pub max_wall_time: Option<f64>,
}

/// The output folder.
#[derive(Args, Clone)]
pub struct OutArgs {
    /// Output folder.
    #[arg(long, default_value = "out")]
    pub out: PathBuf,
}

/// The HTML report of `run`, `compare`, `control` and `modes`.
#[derive(Args, Clone, Default)]
pub struct ReportArgs {
    /// Do not write report.html (the animated, self-contained page of the results).
    #[arg(long)]
    pub no_report: bool,
}

/// The HTML report and the animation as a GIF, for `run` and `compare`.
#[derive(Args, Clone, Default)]
pub struct AnimationArgs {
    #[command(flatten)]
    pub report: ReportArgs,
    /// Also write the animation as an animated GIF to this file.
    #[arg(long, value_name = "FILE")]
    pub gif: Option<PathBuf>,
}

impl AnimationArgs {
    /// Whether a report is needed at all (for the page or the GIF).
    pub fn wanted(&self) -> bool {
        !self.report.no_report || self.gif.is_some()
    }
}

/// The internal loads and the design checks, for `run` and `compare`.
#[derive(Args, Clone, Default)]
pub struct CheckArgs {
    /// Fail (exit status 1, after writing every output) when a design check fails; without it
    /// a failed check is a finding, reported, and the exit status stays 0.
    #[arg(long)]
    pub strict: bool,
    /// Do not write loads.csv (the internal loads at every sample, the largest output); the
    /// envelope and the checks are still computed and reported.
    #[arg(long)]
    pub no_loads: bool,
}

/// A case with every override: what `run`, `compare`, `modes`, `map` and `control` take.
#[derive(Args, Clone)]
pub struct CaseArgs {
    #[command(flatten)]
    pub source: ScenarioArgs,
    #[command(flatten)]
    pub model: ModelArgs,
    #[command(flatten)]
    pub run: RunArgs,
    #[command(flatten)]
    pub output: OutArgs,
}

impl CaseArgs {
    /// The output folder.
    pub fn out(&self) -> &Path {
        &self.output.out
    }

    /// The scenario with every override applied, and its origin for messages; `default` is the
    /// preset when neither a file nor a preset is given.
    pub fn scenario(&self, default: &str) -> Result<(Scenario, String)> {
        load(&self.source, Some(&self.model), Some(&self.run), default)
    }
}

/// The scenario of `source` with the overrides given, and its origin for messages.
pub fn load(
    source: &ScenarioArgs,
    model: Option<&ModelArgs>,
    run: Option<&RunArgs>,
    default: &str,
) -> Result<(Scenario, String)> {
    let (mut s, origin) = match (&source.scenario, &source.preset) {
        (Some(path), _) => (read_scenario(path)?, path.display().to_string()),
        (None, name) => {
            let name = name.as_deref().unwrap_or(default);
            (Scenario::preset(name)?, format!("preset \"{name}\""))
        }
    };
    let model = model.cloned().unwrap_or_default();
    let run = run.cloned().unwrap_or_default();
    let overrides = Overrides {
        formulation: source.formulation,
        modes: model.modes,
        damping_ratio: model.damping_ratio,
        t_end: run.t_end,
        dt_out: run.dt_out,
        rtol: run.rtol,
        atol: run.atol,
        method: run.method,
        shaper: run.shaper,
        shaped_modes: run.shaped_modes,
        compensation: run.compensation,
        max_wall_time: run.max_wall_time,
    };
    overrides.apply(&mut s);
    Ok((s, origin))
}

/// An output folder in use by a command: its marker ([`boomdyn::io::output::MARKER`]) says
/// the outputs are unfinished until [`Outputs::complete`] is called, after the last of them.
pub struct Outputs {
    dir: PathBuf,
    command: &'static str,
    names: Vec<String>,
}

impl Outputs {
    /// Mark the folder's outputs complete (the marker names those written); call after the
    /// last output is written.
    pub fn complete(&self) -> Result<()> {
        boomdyn::io::output::complete_outputs(&self.dir, self.command, &self.names)
            .with_context(|| format!("cannot use output folder {}", self.dir.display()))
    }
}

/// The name of `file` if it is a file directly inside the folder `dir`.
fn name_inside(dir: &Path, file: &Path) -> Option<String> {
    let parent = match file.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let same = parent.canonicalize().ok()? == dir.canonicalize().ok()?;
    same.then(|| file.file_name()?.to_str().map(str::to_string))
        .flatten()
}

/// Make the output folder ready before any work: create it (and its parents), remove what
/// killed runs left in it, check that it can be written into.
/// Then mark it as being written by `command` and remove the files `outputs` (and `extra`, a
/// file such as `--gif` when it is inside the folder) of an earlier run there, and every file
/// the earlier run's marker names, so that the folder holds the outputs of one run only; the
/// marker says complete once [`Outputs::complete`] is called.
pub fn create_dir(
    dir: &Path,
    command: &'static str,
    outputs: &[&str],
    extra: Option<&Path>,
) -> Result<Outputs> {
    crate::interrupt::watch(dir);
    let context = || format!("cannot use output folder {}", dir.display());
    boomdyn::io::output::prepare_folder(dir).with_context(context)?;
    let mut names: Vec<String> = outputs.iter().map(|n| n.to_string()).collect();
    names.extend(extra.and_then(|f| name_inside(dir, f)));
    boomdyn::io::output::begin_outputs(dir, command, &names).with_context(context)?;
    Ok(Outputs {
        dir: dir.to_owned(),
        command,
        names,
    })
}
