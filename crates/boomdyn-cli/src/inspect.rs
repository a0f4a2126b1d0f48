//! `eval`: the equations at one state as JSON.

use crate::case::{load, ModelArgs, ScenarioArgs};
use anyhow::{bail, Result};
use boomdyn::study::modes::{evaluate, ModesError};

/// `source` selects the scenario (file or preset, formulation), `model` its modes and damping.
pub fn cmd_eval(source: &ScenarioArgs, model: &ModelArgs, state: Option<&[f64]>) -> Result<()> {
    let (scenario, origin) = load(source, Some(model), None, "hold")?;
    let evaluation = match evaluate(&scenario, &origin, state) {
        Err(ModesError::State {
            found,
            expected,
            coordinates,
        }) => bail!(
            "--state has {found} numbers: expected {expected} (z then z' for coordinates {coordinates})"
        ),
        Err(ModesError::NonFiniteState { index, value }) => {
            bail!("--state entry {index} = {value}: expected a finite number")
        }
        other => other?,
    };
    println!("{}", serde_json::to_string_pretty(&evaluation)?);
    Ok(())
}
