//! `eval`: the equations at one state as JSON.

use crate::case::{load, ModelArgs, ScenarioArgs};
use anyhow::Result;
use boomdyn::study::modes::evaluate;

/// `source` selects the scenario (file or preset, formulation), `model` its modes and damping.
pub fn cmd_eval(source: &ScenarioArgs, model: &ModelArgs, state: Option<&[f64]>) -> Result<()> {
    let (scenario, origin) = load(source, Some(model), None, "hold")?;
    let evaluation = evaluate(&scenario, &origin, state)?;
    println!("{}", serde_json::to_string_pretty(&evaluation)?);
    Ok(())
}
