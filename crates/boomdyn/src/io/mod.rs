//! Input and output: scenario files and presets, CSV and JSON writers, figures.

pub mod figure;
pub mod output;
pub mod presets;
pub mod reports;
pub mod scenario;

pub use presets::{preset, PRESETS};
pub use scenario::{PreparedRun, Scenario, ScenarioError};
