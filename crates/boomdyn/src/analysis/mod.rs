//! Analyses built from the equations of motion: static hold forces and equilibria,
//! linearization and natural modes (also of the closed loop), frequencies over the working
//! range, the metrics that compare a flexible run with a rigid one, and the internal loads along
//! the booms.

pub mod checks;
pub(crate) mod frequency_map;
pub mod loads;
pub mod metrics;
pub(crate) mod modal;
pub(crate) mod statics;

pub(crate) use frequency_map::{frequencies_at, frequency_map};
pub use metrics::{compare, Deviations};
pub(crate) use modal::modal_analysis;
pub use modal::{
    AnalysisError, CylinderModel, Equilibrium, ModalAnalysis, NaturalMode, OscillatoryMode,
};
