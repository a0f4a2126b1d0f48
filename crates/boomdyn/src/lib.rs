//! boomdyn: flexible multibody dynamics of articulated booms.
//!
//! A planar chain of elastic booms in floating frames with Ritz modes, hydraulic cylinders with
//! Q = J^T F, a platform mass and gravity, after Hu et al., *Modeling and Simulation of
//! Folding-Boom Aerial Platform Vehicle Based on the Flexible Multi-body Dynamics*.
//!
//! The crate is built in layers, each using only the ones above it in this list (a test,
//! `layers_use_only_the_layers_below_them`, reads every `crate::` path to keep it so):
//!
//! 1. [`model`]: booms, modes, cylinders, drives, platform as data, compiled once into a [`Model`].
//! 2. [`dynamics`]: the equations of motion: mass matrix, generalized forces, energy, hydraulic
//!    flows.
//! 3. [`solve`]: the integrator trait and its implementations.
//! 4. [`control`]: what drives the cylinders in time: manoeuvres, motion profiles, input
//!    shapers, valve commands, active damping.
//! 5. [`simulation`]: one run of a compiled model with its drives: samples and statistics.
//! 6. [`analysis`]: statics, equilibria, linearization and natural modes, frequency maps,
//!    flexible-against-rigid metrics.
//! 7. [`study`]: a scenario prepared and run, compared with its rigid twin, the control study,
//!    the convergence study and parameter sweeps.
//! 8. [`io`]: files: scenario and sweep files read, results written as CSV, JSON and figures.

// Numerical kernels index several arrays with the same coordinate index; iterator chains
// would hide the formulas they implement.
#![allow(clippy::needless_range_loop)]
#![warn(missing_docs)]

pub mod analysis;
pub mod control;
pub(crate) mod dynamics;
pub mod io;
pub mod model;
pub mod simulation;
pub mod solve;
pub mod study;

#[cfg(test)]
mod tests;

