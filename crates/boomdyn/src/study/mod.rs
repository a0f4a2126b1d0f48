//! Studies: a scenario set up and run, the flexible run against its rigid twin, the
//! vibration-control study, the convergence study and parameter sweeps.
//!
//! - [`scenario`]: the complete description of a case ([`Scenario`]), read, validated and
//!   written as TOML.
//! - [`fields`]: every field of the scenario file: unit, meaning, default, allowed range.
//! - [`presets`]: the scenarios that ship with boomdyn.
//! - [`run`]: a case against its rigid, ideally tracked twin ([`run::run`], [`run::compare`]).
//! - [`modes`]: natural modes at a pose, frequency maps, the equations at one state.
//! - [`plant`]: a case stepped from outside with inputs held between communication points
//!   (co-simulation, the FMU).
//! - [`control`]: the same manoeuvre uncontrolled, shaped and actively damped.
//! - [`convergence`]: the same case with more and more modes.
//! - [`sweep`]: parameter studies over scenario fields, parallel and resumable.

pub(crate) mod case;
pub(crate) mod compensation;
pub mod control;
pub mod convergence;
pub mod fields;
pub mod modes;
pub mod plant;
pub mod presets;
pub mod run;
pub mod scenario;
pub mod sweep;

pub use case::{CaseError, HydraulicStart, ShaperTuning};
pub use presets::{preset, PRESETS};
pub use scenario::{Overrides, Scenario, ScenarioError};
