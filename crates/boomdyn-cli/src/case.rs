//! Arguments that select a case (scenario file or preset) and override its settings, declared
//! once and flattened into every command that takes them.

use anyhow::{Context, Result};
use boomdyn::control::ShaperChoice;
use boomdyn::io::read_scenario;
use boomdyn::model::Formulation;
use boomdyn::solve::Method;
use boomdyn::study::Scenario;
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
    if let Some(f) = source.formulation {
        s.formulation = f;
    }
    if let Some(m) = model {
        if let Some(n) = m.modes {
            s.set_modes(n);
        }
        if let Some(z) = m.damping_ratio {
            for b in &mut s.booms {
                b.damping_ratio = z;
            }
        }
    }
    if let Some(r) = run {
        if let Some(t) = r.t_end {
            s.time.t_end = t;
        }
        if let Some(dt) = r.dt_out {
            s.time.dt_out = dt;
        }
        if let Some(x) = r.rtol {
            s.solver.rtol = x;
        }
        if let Some(x) = r.atol {
            s.solver.atol = x;
        }
        if let Some(m) = r.method {
            s.solver.method = m;
        }
        if let Some(k) = r.shaper {
            s.control.shaper = k;
        }
        if let Some(n) = r.shaped_modes {
            s.control.shaped_modes = n;
        }
    }
    Ok((s, origin))
}

/// Create the output folder (and its parents).
pub fn create_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("cannot create output folder {}", dir.display()))
}
