//! Python values to scenarios and back: a scenario dict is the TOML file's tables as plain
//! Python data (dicts, lists, str, int, float, bool), converted through `toml::Value` so that
//! a dict, a TOML string and a file are read by the same parser and validated alike.

use crate::ScenarioError;
use boomdyn::study::{Overrides, Scenario};
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};

/// A Python value as a TOML value; `None` for Python's None (a field left out). `path` names
/// the value in errors (`booms[1].mass`).
fn to_toml(obj: &Bound<'_, PyAny>, path: &str) -> PyResult<Option<toml::Value>> {
    let refuse = |what: String| ScenarioError::new_err(format!("{path}: {what}"));
    if obj.is_none() {
        return Ok(None);
    }
    // bool first: Python's bool is an int.
    if let Ok(b) = obj.cast::<PyBool>() {
        return Ok(Some(toml::Value::Boolean(b.is_true())));
    }
    if obj.is_instance_of::<PyInt>() {
        return match obj.extract::<i64>() {
            Ok(i) => Ok(Some(toml::Value::Integer(i))),
            Err(_) => Err(refuse(format!(
                "the integer {obj} does not fit 64 bits: expected a number of the scenario's range"
            ))),
        };
    }
    if obj.is_instance_of::<PyFloat>() {
        return Ok(Some(toml::Value::Float(obj.extract::<f64>()?)));
    }
    if let Ok(s) = obj.cast::<PyString>() {
        return Ok(Some(toml::Value::String(s.extract::<String>()?)));
    }
    if let Ok(d) = obj.cast::<PyDict>() {
        let mut table = toml::map::Map::new();
        for (key, value) in d.iter() {
            let key: String = key
                .extract()
                .map_err(|_| refuse(format!("the key {key} is not a string")))?;
            let inner = if path.is_empty() {
                key.clone()
            } else {
                format!("{path}.{key}")
            };
            if let Some(v) = to_toml(&value, &inner)? {
                table.insert(key, v);
            }
        }
        return Ok(Some(toml::Value::Table(table)));
    }
    if obj.is_instance_of::<PyList>() || obj.is_instance_of::<PyTuple>() {
        let mut items = Vec::new();
        for (i, item) in obj.try_iter()?.enumerate() {
            let inner = format!("{path}[{}]", i + 1);
            match to_toml(&item?, &inner)? {
                Some(v) => items.push(v),
                None => {
                    return Err(ScenarioError::new_err(format!(
                        "{inner}: None in a list: expected a value"
                    )))
                }
            }
        }
        return Ok(Some(toml::Value::Array(items)));
    }
    // numpy arrays and scalars: their plain Python values.
    if obj.hasattr("tolist")? {
        return to_toml(&obj.call_method0("tolist")?, path);
    }
    Err(refuse(format!(
        "a {} cannot be a scenario value: expected a dict, list, str, int, float or bool",
        obj.get_type().name()?
    )))
}

/// A TOML value as plain Python data.
pub fn to_python<'py>(py: Python<'py>, value: &toml::Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match value {
        toml::Value::String(s) => s.into_pyobject(py)?.into_any(),
        toml::Value::Integer(i) => i.into_pyobject(py)?.into_any(),
        toml::Value::Float(f) => f.into_pyobject(py)?.into_any(),
        toml::Value::Boolean(b) => b.into_pyobject(py)?.to_owned().into_any(),
        toml::Value::Datetime(d) => d.to_string().into_pyobject(py)?.into_any(),
        toml::Value::Array(items) => {
            let list = PyList::empty(py);
            for item in items {
                list.append(to_python(py, item)?)?;
            }
            list.into_any()
        }
        toml::Value::Table(table) => {
            let dict = PyDict::new(py);
            for (key, item) in table {
                dict.set_item(key, to_python(py, item)?)?;
            }
            dict.into_any()
        }
    })
}

/// A boomdyn error as the Python `ScenarioError`, with the CLI's message.
pub fn scenario_error(e: impl std::fmt::Display) -> PyErr {
    ScenarioError::new_err(e.to_string())
}

/// The scenario as the plain data of its TOML file.
pub fn scenario_to_python<'py>(py: Python<'py>, s: &Scenario) -> PyResult<Bound<'py, PyAny>> {
    let value = toml::Value::try_from(s).map_err(scenario_error)?;
    to_python(py, &value)
}

/// A scenario dict as the text of a scenario file.
pub fn dict_to_toml(dict: &Bound<'_, PyAny>) -> PyResult<String> {
    match to_toml(dict, "")? {
        Some(toml::Value::Table(t)) => toml::to_string(&t).map_err(scenario_error),
        _ => Err(PyTypeError::new_err("a scenario dict must be a dict")),
    }
}

/// The scenario a Python argument names, and its origin for messages: a dict (the TOML file's
/// fields), TOML text (a string with a newline or an `=`), a path (str or os.PathLike), or
/// the preset `preset` (default `hold`).
pub fn scenario_from(
    source: Option<&Bound<'_, PyAny>>,
    preset: Option<&str>,
) -> PyResult<(Scenario, String)> {
    let source = source.filter(|s| !s.is_none());
    match (source, preset) {
        (Some(_), Some(_)) => Err(PyTypeError::new_err(
            "give a scenario or a preset, not both",
        )),
        (None, name) => {
            let name = name.unwrap_or("hold");
            Ok((
                Scenario::preset(name).map_err(scenario_error)?,
                format!("preset \"{name}\""),
            ))
        }
        (Some(s), None) => {
            if s.is_instance_of::<PyDict>() {
                let text = dict_to_toml(s)?;
                let origin = "dict";
                return Ok((
                    Scenario::from_toml(&text, origin).map_err(scenario_error)?,
                    origin.into(),
                ));
            }
            if let Ok(text) = s.cast::<PyString>() {
                let text: String = text.extract()?;
                if text.contains('\n') || text.contains('=') {
                    return Ok((
                        Scenario::from_toml_str(&text).map_err(scenario_error)?,
                        "TOML text".into(),
                    ));
                }
            }
            let path: std::path::PathBuf = s.extract().map_err(|_| {
                PyTypeError::new_err(format!(
                    "a scenario is a dict, TOML text or a path, not a {}",
                    s.get_type()
                        .name()
                        .map(|n| n.to_string())
                        .unwrap_or_default()
                ))
            })?;
            Ok((
                boomdyn::io::read_scenario(&path).map_err(scenario_error)?,
                path.display().to_string(),
            ))
        }
    }
}

/// The overrides that `run`, `compare`, `modes` and `run_many` take as keywords, as the CLI
/// takes them as options.
pub const OVERRIDES: [&str; 12] = [
    "formulation",
    "modes",
    "t_end",
    "dt_out",
    "rtol",
    "atol",
    "method",
    "damping_ratio",
    "shaper",
    "shaped_modes",
    "compensation",
    "max_wall_time",
];

/// The keyword overrides of `function`; an unknown keyword is a TypeError, a bad value a
/// ScenarioError naming the field.
pub fn overrides_from(kwargs: Option<&Bound<'_, PyDict>>, function: &str) -> PyResult<Overrides> {
    let mut o = Overrides::default();
    let Some(kwargs) = kwargs else {
        return Ok(o);
    };
    for (key, value) in kwargs.iter() {
        let key: String = key.extract()?;
        if value.is_none() {
            continue;
        }
        let number = |field: &str| -> PyResult<f64> {
            value.extract::<f64>().map_err(|_| {
                ScenarioError::new_err(format!("{field} = {value}: expected a number"))
            })
        };
        let count = |field: &str| -> PyResult<usize> {
            value.extract::<usize>().map_err(|_| {
                ScenarioError::new_err(format!("{field} = {value}: expected a whole number >= 0"))
            })
        };
        let text = |field: &str| -> PyResult<String> {
            value.extract::<String>().map_err(|_| {
                ScenarioError::new_err(format!("{field} = {value}: expected a string"))
            })
        };
        match key.as_str() {
            "formulation" => {
                o.formulation = Some(text("formulation")?.parse().map_err(scenario_error)?)
            }
            "modes" => o.modes = Some(count("modes")?),
            "t_end" => o.t_end = Some(number("t_end")?),
            "dt_out" => o.dt_out = Some(number("dt_out")?),
            "rtol" => o.rtol = Some(number("rtol")?),
            "atol" => o.atol = Some(number("atol")?),
            "method" => o.method = Some(text("method")?.parse().map_err(scenario_error)?),
            "damping_ratio" => o.damping_ratio = Some(number("damping_ratio")?),
            "shaper" => o.shaper = Some(text("shaper")?.parse().map_err(scenario_error)?),
            "shaped_modes" => o.shaped_modes = Some(count("shaped_modes")?),
            "compensation" => {
                o.compensation = Some(text("compensation")?.parse().map_err(scenario_error)?)
            }
            "max_wall_time" => o.max_wall_time = Some(number("max_wall_time")?),
            other => {
                return Err(PyTypeError::new_err(format!(
                "{function}() got an unexpected keyword argument '{other}': the overrides are {}",
                OVERRIDES.join(", ")
            )))
            }
        }
    }
    Ok(o)
}
