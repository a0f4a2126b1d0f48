//! `eval`: the equations at one state as JSON.

use crate::case::CaseArgs;
use anyhow::{bail, Result};
use boomdyn::model::{Formulation, Model};

/// `case` selects the scenario and its overrides (file or preset, modes, damping ratio).
pub fn cmd_eval(
    case: CaseArgs,
    formulation: Option<Formulation>,
    state: Option<&[f64]>,
) -> Result<()> {
    let (scenario, origin) = case.scenario(formulation)?;
    let prepared = scenario.prepare(&origin)?;
    let model = Model::compile(&prepared.analysis_arm(), prepared.formulation)?;
    let nz = model.coordinates();
    let x = match state {
        Some(x) if x.len() == 2 * nz => x.to_vec(),
        Some(x) => bail!(
            "--state has {} numbers: expected {} (z then z' for coordinates {})",
            x.len(),
            2 * nz,
            model.coordinate_names().join(", ")
        ),
        None => prepared.initial_state(&model),
    };
    if let Some(i) = x.iter().position(|v| !v.is_finite()) {
        bail!(
            "--state entry {} = {}: expected a finite number",
            i + 1,
            x[i]
        );
    }
    let evaluation = model.evaluate(&x[..nz], &x[nz..]);
    println!("{}", serde_json::to_string_pretty(&evaluation)?);
    Ok(())
}
