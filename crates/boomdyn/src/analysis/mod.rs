//! Analyses built from the equations of motion: static hold forces and equilibria,
//! linearization and natural modes (also of the closed loop), frequencies over the working
//! range, and the metrics that compare a flexible run with a rigid one.

pub(crate) mod frequency_map;
pub mod metrics;
pub(crate) mod modal;
pub(crate) mod statics;

pub(crate) use frequency_map::{frequencies_at, frequency_map};
pub use metrics::{compare, Deviations};
pub use modal::{
    linearize, modal_analysis, natural_modes, static_equilibrium, AnalysisError, CylinderModel,
    Equilibrium, Linearization, ModalAnalysis, NaturalMode,
};
