//! Scenario files: TOML read from disk into a [`Scenario`].

use crate::study::{Scenario, ScenarioError};
use std::path::Path;

/// Read and parse a scenario file; errors name the file.
pub fn read_scenario(path: &Path) -> Result<Scenario, ScenarioError> {
    let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Read {
        path: path.display().to_string(),
        source,
    })?;
    Scenario::from_toml(&text, &path.display().to_string())
}
