//! The outcome of `run` or `compare` as Python sees it: the samples of both runs copied once
//! into numpy arrays on request, the CLI's CSV and summary.json, and how each run ended.

use boomdyn::analysis::metrics::Deviations;
use boomdyn::io::output::{write_results, CompareSummary, RunReport, RunSummary};
use boomdyn::simulation::RunResult;
use boomdyn::study::run::RunOutcome;
use numpy::PyArray1;
use pyo3::exceptions::{PyOSError, PyValueError};
use pyo3::prelude::*;

/// A named channel: (name, SI unit, samples).
type NamedColumn<'py> = (String, &'static str, Bound<'py, PyArray1<f64>>);

/// One case run: the scenario's formulation and its rigid twin, kept in Rust (for the CSV,
/// byte for byte the CLI's) until Python takes its columns.
#[pyclass(frozen, module = "boomdyn._boomdyn")]
pub struct Outcome {
    outcome: RunOutcome,
    /// Set by `compare`: the deviations of Figs. 3-6 and the wall time of both runs (s).
    comparison: Option<(Deviations, f64)>,
}

impl Outcome {
    pub fn new(outcome: RunOutcome, comparison: Option<(Deviations, f64)>) -> Outcome {
        Outcome {
            outcome,
            comparison,
        }
    }

    fn which(&self, which: &str) -> PyResult<&RunResult> {
        match which {
            "run" => Ok(&self.outcome.run),
            "ideal" => Ok(&self.outcome.ideal),
            other => Err(PyValueError::new_err(format!(
                "which = {other:?}: expected \"run\" or \"ideal\""
            ))),
        }
    }

    fn reports(&self) -> (RunReport, RunReport) {
        let o = &self.outcome;
        let name = o.scenario.formulation.name();
        let forces = &o.initial_forces;
        (
            RunReport::new(&o.run, name, forces.clone()).with_hydraulic_start(&o.hydraulic_start),
            RunReport::new(&o.ideal, "rigid", forces.clone()),
        )
    }
}

#[pymethods]
impl Outcome {
    /// The columns of run `which` ("run" or "ideal"): (name, SI unit, float64 array), in the
    /// order of the CSV file; each call copies the samples once.
    fn columns<'py>(&self, py: Python<'py>, which: &str) -> PyResult<Vec<NamedColumn<'py>>> {
        Ok(self
            .which(which)?
            .results
            .columns()
            .into_iter()
            .map(|c| (c.name, c.unit, PyArray1::from_slice(py, c.values)))
            .collect())
    }

    /// Write the CSV of run `which`: the CLI's `timeseries.csv` (or `flexible.csv`/`rigid.csv`).
    fn write_csv(&self, which: &str, path: std::path::PathBuf) -> PyResult<()> {
        write_results(&path, &self.which(which)?.results)
            .map_err(|e| PyOSError::new_err(e.to_string()))
    }

    /// The CLI's summary.json: that of `boomdyn compare` after `compare`, else `boomdyn run`'s.
    fn summary_json(&self) -> PyResult<String> {
        let o = &self.outcome;
        let (run, ideal) = self.reports();
        let text = match &self.comparison {
            Some((deviations, wall_time_s)) => serde_json::to_string(&CompareSummary {
                scenario: &o.scenario,
                flexible: run,
                rigid: ideal,
                deviations: *deviations,
                metrics: o.metrics.clone(),
                shaper: o.shaper.clone(),
                checks: o.checks.clone(),
                loads: o.envelope.clone(),
                stability: o.stability.clone(),
                wall_time_s: *wall_time_s,
            }),
            None => serde_json::to_string(&RunSummary {
                scenario: &o.scenario,
                run,
                ideal,
                metrics: o.metrics.clone(),
                shaper: o.shaper.clone(),
                checks: o.checks.clone(),
                loads: o.envelope.clone(),
                stability: o.stability.clone(),
            }),
        };
        text.map_err(|e| PyValueError::new_err(e.to_string()))
    }

    /// How run `which` stopped early, if it did: (message, time reached in s).
    fn failure(&self, which: &str) -> PyResult<Option<(String, f64)>> {
        Ok(self
            .which(which)?
            .failure
            .as_ref()
            .map(|e| (e.to_string(), e.time_reached())))
    }

    /// The formulation of the run ("full", "paper" or "rigid").
    fn formulation(&self) -> &'static str {
        self.outcome.scenario.formulation.name()
    }
}
