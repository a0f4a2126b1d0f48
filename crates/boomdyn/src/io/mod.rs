//! Files: reading scenario and sweep files, writing CSV and JSON results, figures, and the
//! commented TOML form of a scenario. Nothing here computes a result.

pub mod config;
pub(crate) mod figure;
pub mod output;
pub mod reports;
pub mod scenario_file;
pub mod sweep;

pub use scenario_file::read_scenario;
pub use sweep::{merge_shards, read_sweep, run_study};
