//! Analyses built from the equations of motion: static hold forces and equilibria,
//! linearization and natural modes, comparison metrics.

pub mod metrics;
pub mod modal;
pub mod statics;
pub mod survey;

pub use metrics::{compare, Deviations};
pub use modal::{
    linearize, modal_analysis, natural_modes, static_equilibrium, AnalysisError, CylinderModel,
    Equilibrium, Linearization, ModalAnalysis, NaturalMode,
};
pub use statics::hold_preloads;
pub use survey::{convergence_study, frequencies_at, frequency_map, ConvergenceRow};
