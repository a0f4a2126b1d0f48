//! Analyses built from the equations of motion: static hold forces.

pub mod statics;

pub use statics::hold_preloads;
