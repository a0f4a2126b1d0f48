//! `eval`: the equations at one state as JSON.

use crate::case::CaseArgs;
use anyhow::Result;
use boomdyn::model::Formulation;
use boomdyn::study::modes::evaluate;

/// `case` selects the scenario and its overrides (file or preset, modes, damping ratio).
pub fn cmd_eval(
    case: CaseArgs,
    formulation: Option<Formulation>,
    state: Option<&[f64]>,
) -> Result<()> {
    let (scenario, origin) = case.scenario(formulation)?;
    let evaluation = evaluate(&scenario, &origin, state)?;
    println!("{}", serde_json::to_string_pretty(&evaluation)?);
    Ok(())
}
