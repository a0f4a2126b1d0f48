//! Arguments that select a case (scenario file or preset) and override its settings.

use anyhow::{Context, Result};
use boomdyn::control::ShaperChoice;
use boomdyn::model::Formulation;
use boomdyn::solve::Method;
use boomdyn::study::{preset, Scenario};
use clap::Args;
use std::path::{Path, PathBuf};

#[derive(Args, Clone, Default)]
pub struct CaseArgs {
    /// Scenario file (TOML); see `boomdyn config`.
    pub scenario: Option<PathBuf>,
    /// Preset to run instead of a file (default: hold; luffing for `control`).
    #[arg(long, conflicts_with = "scenario")]
    pub preset: Option<String>,
    /// Ritz modes per boom, for every boom.
    #[arg(long)]
    pub modes: Option<usize>,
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
    /// Structural damping ratio of every mode of every boom (0 in the paper).
    #[arg(long, allow_hyphen_values = true)]
    pub damping_ratio: Option<f64>,
    /// Input shaper of the manoeuvre: none, zv, zvd or ei.
    #[arg(long)]
    pub shaper: Option<ShaperChoice>,
    /// Lowest modes the shaper cancels.
    #[arg(long)]
    pub shaped_modes: Option<usize>,
    /// Output folder.
    #[arg(long, default_value = "out")]
    pub out: PathBuf,
}

impl CaseArgs {
    /// The scenario with the command-line overrides applied, and its origin for messages.
    pub fn scenario(&self, formulation: Option<Formulation>) -> Result<(Scenario, String)> {
        let (mut s, origin) = match (&self.scenario, &self.preset) {
            (Some(path), _) => (
                boomdyn::io::read_scenario(path)?,
                path.display().to_string(),
            ),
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
        if let Some(z) = self.damping_ratio {
            for b in &mut s.booms {
                b.damping_ratio = z;
            }
        }
        if let Some(m) = self.method {
            s.solver.method = m;
        }
        if let Some(k) = self.shaper {
            s.control.shaper = k;
        }
        if let Some(n) = self.shaped_modes {
            s.control.shaped_modes = n;
        }
        Ok((s, origin))
    }
}

/// Create the output folder (and its parents).
pub fn create_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("cannot create output folder {}", dir.display()))
}
