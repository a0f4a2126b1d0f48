//! Analyses built from the equations of motion: static hold forces, comparison metrics.

pub mod metrics;
pub mod statics;

pub use metrics::{compare, Deviations};
pub use statics::hold_preloads;
