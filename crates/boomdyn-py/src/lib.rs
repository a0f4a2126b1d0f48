//! `boomdyn._boomdyn`: the native module of the `boomdyn` Python package, on the public API of
//! the `boomdyn` crate. The Python side (`python/boomdyn/`) gives it its documented shape
//! (`boomdyn.run`, `Result`, `boomdyn.sweep`, ...); this module converts scenarios, runs the
//! work off the GIL (stoppable by Ctrl-C, panics caught: [`interrupt`]) and hands the samples
//! over as numpy arrays.

mod convert;
mod interrupt;
mod outcome;
mod sweep;

use boomdyn::analysis::CylinderModel;
use boomdyn::study::run::{comparable, compare_set_up, SetUp};
use boomdyn::study::{Overrides, Scenario, PRESETS};
use convert::{overrides_from, scenario_error, scenario_from, scenario_to_python};
use interrupt::{guarded, interruptible, until, with_threads};
use numpy::{PyArray1, PyArray2};
use outcome::Outcome;
use pyo3::create_exception;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use rayon::prelude::*;
use std::sync::atomic::AtomicBool;

create_exception!(
    _boomdyn,
    ScenarioError,
    PyValueError,
    "A scenario (or sweep) refused: the message names the field, the value and what is allowed, as the CLI's does."
);
create_exception!(
    _boomdyn,
    InternalError,
    PyRuntimeError,
    "A bug in boomdyn (a caught Rust panic), with its message; please report it."
);

/// The names of the presets.
#[pyfunction]
fn presets() -> Vec<&'static str> {
    PRESETS.iter().map(|(name, _)| *name).collect()
}

/// The complete scenario of a preset as a dict with the fields of the TOML file.
#[pyfunction]
fn scenario<'py>(py: Python<'py>, preset: &str) -> PyResult<Bound<'py, PyAny>> {
    guarded(|| scenario_to_python(py, &Scenario::preset(preset).map_err(scenario_error)?))
}

/// A scenario (dict, TOML text or path) read, validated and returned as a dict.
#[pyfunction]
fn load<'py>(py: Python<'py>, source: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
    guarded(|| {
        let (s, origin) = scenario_from(Some(source), None)?;
        s.validate(&origin).map_err(scenario_error)?;
        scenario_to_python(py, &s)
    })
}

/// The scenario (dict, TOML text or path) as the text of a scenario file, validated first.
#[pyfunction]
fn to_toml(source: &Bound<'_, PyAny>) -> PyResult<String> {
    guarded(|| {
        let (s, origin) = scenario_from(Some(source), None)?;
        s.validate(&origin).map_err(scenario_error)?;
        s.to_toml().map_err(scenario_error)
    })
}

/// A dict of plain data (a sweep definition) as TOML text, None values left out.
#[pyfunction]
fn toml_text(dict: &Bound<'_, PyAny>) -> PyResult<String> {
    guarded(|| convert::dict_to_toml(dict))
}

/// A scenario with the keyword overrides applied, and its origin.
fn case(
    source: Option<&Bound<'_, PyAny>>,
    preset: Option<&str>,
    overrides: Option<&Bound<'_, PyDict>>,
    function: &str,
) -> PyResult<(Scenario, String)> {
    let o: Overrides = overrides_from(overrides, function)?;
    let (s, origin) = scenario_from(source, preset)?;
    Ok((s.with(&o), origin))
}

/// Run a case and its rigid, ideally tracked twin (what `boomdyn run` does).
#[pyfunction]
#[pyo3(signature = (scenario=None, preset=None, overrides=None))]
fn run(
    py: Python<'_>,
    scenario: Option<&Bound<'_, PyAny>>,
    preset: Option<&str>,
    overrides: Option<&Bound<'_, PyDict>>,
) -> PyResult<Outcome> {
    guarded(|| {
        let (s, origin) = case(scenario, preset, overrides, "run")?;
        let set_up = SetUp::new(&s, &origin).map_err(scenario_error)?;
        let outcome = interruptible(py, |stop| set_up.run(&mut until(stop)))?;
        Ok(Outcome::new(outcome.map_err(scenario_error)?, None))
    })
}

/// Run a flexible case against the rigid arm (what `boomdyn compare` does).
#[pyfunction]
#[pyo3(signature = (scenario=None, preset=None, overrides=None))]
fn compare(
    py: Python<'_>,
    scenario: Option<&Bound<'_, PyAny>>,
    preset: Option<&str>,
    overrides: Option<&Bound<'_, PyDict>>,
) -> PyResult<Outcome> {
    guarded(|| {
        let start = std::time::Instant::now();
        let (s, origin) = case(scenario, preset, overrides, "compare")?;
        comparable(&s).map_err(scenario_error)?;
        let set_up = SetUp::new(&s, &origin).map_err(scenario_error)?;
        let c = interruptible(py, |stop| compare_set_up(set_up, &mut until(stop)))?
            .map_err(scenario_error)?;
        let wall = start.elapsed().as_secs_f64();
        Ok(Outcome::new(c.outcome, Some((c.deviations, wall))))
    })
}

/// Run many cases in parallel on `threads` threads (None: all cores), without the GIL. Each
/// entry is an Outcome or, for a scenario refused or a case that panicked, (index, kind,
/// message) with kind "scenario" or "internal".
#[pyfunction]
#[pyo3(signature = (scenarios, threads=None, overrides=None))]
fn run_many<'py>(
    py: Python<'py>,
    scenarios: &Bound<'py, PyList>,
    threads: Option<usize>,
    overrides: Option<&Bound<'py, PyDict>>,
) -> PyResult<Vec<Bound<'py, PyAny>>> {
    guarded(|| {
        let o = overrides_from(overrides, "run_many")?;
        let mut prepared: Vec<Result<SetUp, String>> = Vec::new();
        for item in scenarios.iter() {
            prepared.push(match scenario_from(Some(&item), None) {
                Ok((s, origin)) => SetUp::new(&s.with(&o), &origin).map_err(|e| e.to_string()),
                Err(e) if e.is_instance_of::<ScenarioError>(py) => Err(e.value(py).to_string()),
                Err(e) => return Err(e),
            });
        }
        let results = interruptible(py, |stop: &AtomicBool| {
            with_threads(threads, || {
                prepared
                    .into_par_iter()
                    .map(|p| {
                        p.map(|set_up| {
                            std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                                set_up.run(&mut until(stop))
                            }))
                        })
                    })
                    .collect::<Vec<_>>()
            })
        })??;
        let mut out = Vec::new();
        for (i, r) in results.into_iter().enumerate() {
            let failed = |kind: &str, message: String| (i, kind.to_string(), message);
            out.push(match r {
                Ok(Ok(Ok(outcome))) => Bound::new(py, Outcome::new(outcome, None))?.into_any(),
                Ok(Ok(Err(e))) => failed("scenario", e.to_string())
                    .into_pyobject(py)?
                    .into_any(),
                Ok(Err(panic)) => failed("internal", interrupt::panic_message(panic))
                    .into_pyobject(py)?
                    .into_any(),
                Err(message) => failed("scenario", message).into_pyobject(py)?.into_any(),
            });
        }
        Ok(out)
    })
}

/// Natural modes at the static equilibrium of the scenario's pose (or `pose`, rad), as
/// `boomdyn modes` computes them: a dict of numpy arrays and lists.
#[pyfunction]
#[pyo3(signature = (scenario=None, preset=None, overrides=None, pose=None, cylinders="locked"))]
fn modes<'py>(
    py: Python<'py>,
    scenario: Option<&Bound<'py, PyAny>>,
    preset: Option<&str>,
    overrides: Option<&Bound<'py, PyDict>>,
    pose: Option<Vec<f64>>,
    cylinders: &str,
) -> PyResult<Bound<'py, PyDict>> {
    guarded(|| {
        let (s, origin) = case(scenario, preset, overrides, "modes")?;
        let cylinders: CylinderModel = cylinders
            .parse()
            .map_err(|e: String| ScenarioError::new_err(format!("cylinders: {e}")))?;
        let a = py
            .detach(|| boomdyn::study::modes::modes(&s, &origin, pose.as_deref(), cylinders))
            .map_err(scenario_error)?;
        let d = PyDict::new(py);
        let column = |f: &dyn Fn(&boomdyn::analysis::NaturalMode) -> f64| {
            PyArray1::from_vec(py, a.modes.iter().map(f).collect())
        };
        d.set_item(
            "frequencies_hz",
            column(&|m| m.frequency_hz.unwrap_or(f64::NAN)),
        )?;
        d.set_item(
            "growth_rates",
            column(&|m| m.growth_rate.unwrap_or(f64::NAN)),
        )?;
        d.set_item("damping_ratios", column(&|m| m.damping_ratio))?;
        d.set_item("eigenvalues", column(&|m| m.eigenvalue))?;
        let shapes: Vec<Vec<f64>> = a.modes.iter().map(|m| m.shape.clone()).collect();
        let shapes = if shapes.is_empty() {
            PyArray2::zeros(py, [0, a.coordinate_names().len()], false)
        } else {
            PyArray2::from_vec2(py, &shapes).map_err(|e| PyValueError::new_err(e.to_string()))?
        };
        d.set_item("shapes", shapes)?;
        d.set_item("coordinates", a.coordinate_names().to_vec())?;
        let labels: Vec<String> = a
            .modes
            .iter()
            .enumerate()
            .map(|(i, m)| {
                let head = match (m.frequency_hz, m.growth_rate) {
                    (Some(f), _) => {
                        format!("mode {}: {f:.3} Hz, damping {:.2e}", i + 1, m.damping_ratio)
                    }
                    (None, Some(g)) => format!("mode {}: unstable, growth {g:.3}/s", i + 1),
                    _ => format!("mode {}", i + 1),
                };
                let dominant: Vec<String> = m
                    .dominant
                    .iter()
                    .map(|(n, share)| format!("{n} {:.0}%", 100.0 * share))
                    .collect();
                format!("{head} ({})", dominant.join(", "))
            })
            .collect();
        d.set_item("labels", labels)?;
        d.set_item("equilibrium", PyArray1::from_slice(py, &a.equilibrium.z))?;
        d.set_item(
            "preloads",
            PyArray1::from_slice(py, &a.equilibrium.preloads),
        )?;
        Ok(d)
    })
}

/// For the tests: panic, on the calling thread or inside work run off the GIL (`in_work`), to
/// show that a panic arrives as InternalError and the interpreter goes on.
#[pyfunction]
fn _panic_for_tests(py: Python<'_>, in_work: bool) -> PyResult<()> {
    guarded(|| {
        if in_work {
            interruptible(py, |_| -> () { panic!("a test panic off the GIL") })
        } else {
            panic!("a test panic on the calling thread")
        }
    })
}

/// The module.
#[pymodule]
fn _boomdyn(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("ScenarioError", py.get_type::<ScenarioError>())?;
    m.add("InternalError", py.get_type::<InternalError>())?;
    m.add("OVERRIDES", convert::OVERRIDES.to_vec())?;
    m.add_function(wrap_pyfunction!(presets, m)?)?;
    m.add_function(wrap_pyfunction!(scenario, m)?)?;
    m.add_function(wrap_pyfunction!(load, m)?)?;
    m.add_function(wrap_pyfunction!(to_toml, m)?)?;
    m.add_function(wrap_pyfunction!(toml_text, m)?)?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(compare, m)?)?;
    m.add_function(wrap_pyfunction!(run_many, m)?)?;
    m.add_function(wrap_pyfunction!(modes, m)?)?;
    m.add_function(wrap_pyfunction!(_panic_for_tests, m)?)?;
    m.add_class::<Outcome>()?;
    m.add_class::<sweep::PyStudy>()?;
    m.add_class::<sweep::PyJournal>()?;
    Ok(())
}
