//! `report.html`: one self-contained page per `run`, `compare`, `control` and `modes`, with
//! the arm animated to scale and everything else the command wrote, readable offline.
//!
//! The page holds, inline and nothing else (no network, no external fonts, images or scripts):
//! - the animation ([`Animation`]): each boom's deflected centre line, the cylinders between
//!   their ends coloured by force (or piston pressure), the platform and its path; the
//!   deflection magnified (by default the largest deflection drawn as 5 % of its boom's
//!   length); the rigid arm as a grey ghost (`run`, `compare`), the control variants side by
//!   side, or each natural mode oscillating (`modes`). Its data is embedded as JSON and drawn
//!   by the project's own `report.js` (with `report.css`, both in this folder and included at
//!   compile time), which reads a URL fragment such as `#t=2.5&scale=200&paused`;
//! - the figures as inline SVG, the summary (solver statistics, deviations, metrics) as
//!   tables, the warnings, and the scenario as run (TOML).
//!
//! [`Report::write_gif`] draws the same animation as an animated GIF. Nothing here computes a result: the
//! drawings come from [`crate::simulation::ArmPose`] and the runs as given.

mod animation;
mod gif;
mod html;

pub use animation::{
    Animation, CylinderTrack, Kind, Oscillation, Panel, Track, DEFAULT_DEFLECTION_FRACTION,
};

use crate::analysis::ModalAnalysis;
use crate::io::figure::FigureError;
use crate::io::output::{write_atomically, OutputError};
use crate::model::{Formulation, Model, ModelError};
use crate::study::control::StudyRow;
use crate::study::run::{Comparison, RunOutcome};
use crate::study::{Scenario, ScenarioError};
use animation::{PanelInput, TrackInput};
use std::path::{Path, PathBuf};

/// File name of the report in an output folder.
pub const FILE_NAME: &str = "report.html";

/// Why a report could not be made or written.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// The scenario cannot be set up again to draw its arm.
    #[error("report: {0}")]
    Scenario(#[from] ScenarioError),
    /// The arm cannot be compiled for drawing.
    #[error("report: {0}")]
    Model(#[from] ModelError),
    /// A figure could not be drawn or read.
    #[error("report: {0}")]
    Figure(#[from] FigureError),
    /// A figure file could not be read.
    #[error("report: cannot read figure {path}: {source}")]
    ReadFigure {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The summary could not be turned into tables.
    #[error("report: the summary cannot be serialized: {0}")]
    Summary(#[from] serde_json::Error),
    /// The file could not be written.
    #[error(transparent)]
    Output(#[from] OutputError),
    /// The GIF could not be drawn or encoded.
    #[error("cannot draw the GIF {path}: {message}")]
    Gif {
        /// The file.
        path: PathBuf,
        /// What failed.
        message: String,
    },
}

/// A figure inlined in the page.
#[derive(Debug, Clone)]
pub struct InlineFigure {
    /// Caption.
    pub title: String,
    /// The SVG document.
    pub svg: String,
}

/// Everything one page shows; [`Report::html`] lays it out, [`Report::write`] writes it.
#[derive(Debug, Clone)]
pub struct Report {
    /// Page title, e.g. "compare: preset \"hold\"".
    pub title: String,
    /// One line under the title: what the animation shows.
    pub subtitle: String,
    /// The animation.
    pub animation: Animation,
    /// Figures, in order.
    pub figures: Vec<InlineFigure>,
    /// The summary as written to the command's JSON file (sections become tables).
    pub summary: serde_json::Value,
    /// Warnings about the results.
    pub warnings: Vec<String>,
    /// The scenario as run, as TOML.
    pub scenario_toml: String,
}

/// The scenario's arm compiled in its formulation and rigid, for drawing.
fn models(scenario: &Scenario, origin: &str) -> Result<(Model, Model), ReportError> {
    let prepared = scenario.prepare(origin)?;
    Ok((
        Model::compile(&prepared.arm, scenario.formulation)?,
        Model::compile(&prepared.arm, Formulation::Rigid)?,
    ))
}

fn failure_warnings(runs: &[(&str, &crate::simulation::RunResult)]) -> Vec<String> {
    runs.iter()
        .filter_map(|(label, r)| {
            r.failure.as_ref().map(|e| {
                format!(
                    "{label} run stopped at t = {} s: {e}",
                    r.results.t_reached()
                )
            })
        })
        .collect()
}

impl Report {
    fn new(
        title: String,
        subtitle: String,
        animation: Animation,
        scenario: &Scenario,
        warnings: Vec<String>,
    ) -> Report {
        Report {
            title,
            subtitle,
            animation,
            figures: Vec::new(),
            summary: serde_json::Value::Null,
            warnings,
            scenario_toml: scenario
                .to_toml()
                .unwrap_or_else(|e| format!("# the scenario cannot be shown as TOML: {e}")),
        }
    }

    /// A page of `outcome` with its twin drawn as a grey ghost named `twin` ("rigid", or
    /// "rigid, ideally tracked"); `command` titles it.
    fn with_twin(
        kind: Kind,
        command: &str,
        outcome: &RunOutcome,
        origin: &str,
        twin: &str,
    ) -> Result<Report, ReportError> {
        let s = &outcome.scenario;
        let (model, rigid) = models(s, origin)?;
        let label = match s.formulation {
            Formulation::Rigid => "rigid".to_string(),
            f => format!("flexible ({})", f.name()),
        };
        let panels = [PanelInput {
            title: format!("{label} arm, with the {twin} arm in grey"),
            tracks: vec![
                TrackInput {
                    label: label.clone(),
                    ghost: false,
                    results: &outcome.run.results,
                    model: &model,
                },
                TrackInput {
                    label: twin.to_string(),
                    ghost: true,
                    results: &outcome.ideal.results,
                    model: &rigid,
                },
            ],
        }];
        let mut warnings = outcome.metrics.warnings();
        warnings.extend(failure_warnings(&[
            (&label, &outcome.run),
            (twin, &outcome.ideal),
        ]));
        Ok(Report::new(
            format!("{command}: {origin}"),
            format!("{label} against the {twin} arm (grey dashed ghost)"),
            animation::Animation::runs(kind, &panels),
            s,
            warnings,
        ))
    }

    /// The page of `boomdyn run`: the run beside its rigid, ideally tracked twin (a ghost),
    /// with figures of the platform's deviation from that path and the cylinder forces.
    pub fn run(outcome: &RunOutcome, origin: &str) -> Result<Report, ReportError> {
        // With every cylinder passive the twin is the rigid arm itself.
        let driven = outcome
            .run
            .results
            .cylinders
            .iter()
            .any(|c| c.reference.is_some());
        let twin = if driven {
            "rigid, ideally tracked"
        } else {
            "rigid"
        };
        let mut report = Report::with_twin(Kind::Run, "run", outcome, origin, twin)?;
        report.figures = html::run_figures(&outcome.run.results, &outcome.ideal.results)?;
        Ok(report)
    }

    /// The page of `boomdyn compare`: the flexible arm beside the rigid one (a ghost).
    pub fn compare(comparison: &Comparison, origin: &str) -> Result<Report, ReportError> {
        Report::with_twin(
            Kind::Compare,
            "compare",
            &comparison.outcome,
            origin,
            "rigid",
        )
    }

    /// The page of `boomdyn control`: the flexible run of every variant side by side.
    pub fn control(
        scenario: &Scenario,
        origin: &str,
        rows: &[StudyRow],
    ) -> Result<Report, ReportError> {
        let (model, _) = models(scenario, origin)?;
        let panels: Vec<PanelInput<'_>> = rows
            .iter()
            .filter_map(|r| {
                r.run.as_ref().map(|run| PanelInput {
                    title: r.variant.clone(),
                    tracks: vec![TrackInput {
                        label: r.variant.clone(),
                        ghost: false,
                        results: &run.results,
                        model: &model,
                    }],
                })
            })
            .collect();
        let mut warnings = Vec::new();
        for r in rows {
            warnings.extend(
                r.metrics
                    .warnings()
                    .into_iter()
                    .map(|w| format!("{}: {w}", r.variant)),
            );
            if let Some(e) = &r.failure {
                warnings.push(format!("{} run: {e}", r.variant));
            }
        }
        Ok(Report::new(
            format!("control: {origin}"),
            format!(
                "the same manoeuvre, {} formulation, uncontrolled, input-shaped and actively damped, side by side",
                scenario.formulation.name()
            ),
            animation::Animation::runs(Kind::Control, &panels),
            scenario,
            warnings,
        ))
    }

    /// The page of `boomdyn modes`: the first `count` mode shapes, each oscillating about the
    /// equilibrium, labelled with its frequency and damping.
    pub fn modes(
        scenario: &Scenario,
        origin: &str,
        analysis: &ModalAnalysis,
        count: usize,
    ) -> Report {
        let warnings = analysis
            .modes
            .iter()
            .take(count)
            .enumerate()
            .filter(|(_, m)| m.frequency_hz.is_none())
            .map(|(i, m)| {
                format!(
                    "mode {} is unstable (growth rate {:.3} 1/s): the pose is no stable equilibrium",
                    i + 1,
                    m.growth_rate.unwrap_or(0.0)
                )
            })
            .collect();
        Report::new(
            format!("modes: {origin}"),
            format!(
                "natural modes at the static equilibrium, {} formulation; the drawings oscillate slowed down",
                scenario.formulation.name()
            ),
            animation::Animation::modes(analysis, count),
            scenario,
            warnings,
        )
    }

    /// Set the summary tables from `summary` (the command's JSON summary; its `scenario` is
    /// shown as TOML instead).
    pub fn with_summary(mut self, summary: &impl serde::Serialize) -> Result<Report, ReportError> {
        self.summary = serde_json::to_value(summary)?;
        Ok(self)
    }

    /// Inline the SVG figures `files` (as the command wrote them), captioned by their stems.
    pub fn with_figure_files(mut self, files: &[PathBuf]) -> Result<Report, ReportError> {
        for path in files {
            let svg = std::fs::read_to_string(path).map_err(|source| ReportError::ReadFigure {
                path: path.clone(),
                source,
            })?;
            let title = path
                .file_stem()
                .map_or(String::new(), |s| s.to_string_lossy().into_owned());
            self.figures.push(InlineFigure { title, svg });
        }
        Ok(self)
    }

    /// The page.
    pub fn html(&self) -> String {
        html::page(self)
    }

    /// Write the page to `dir/report.html` (completely or not at all); returns its path.
    pub fn write(&self, dir: &Path) -> Result<PathBuf, ReportError> {
        let path = dir.join(FILE_NAME);
        write_atomically(&path, self.html().as_bytes())?;
        Ok(path)
    }

    /// Write the animation's first panel as an animated GIF to `path` (completely or not at
    /// all), in real time at 12.5 frames per second.
    pub fn write_gif(&self, path: &Path) -> Result<(), ReportError> {
        let bytes = gif::encode(&self.animation).map_err(|message| ReportError::Gif {
            path: path.to_owned(),
            message,
        })?;
        write_atomically(path, &bytes)?;
        Ok(())
    }
}
