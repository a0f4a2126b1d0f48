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

/// The numerical core's internals, for the benchmarks and for research code that needs the
/// right-hand side itself: compiled only with the `internals` feature, unstable, and not part
/// of the documented API.
#[cfg(feature = "internals")]
#[doc(hidden)]
pub mod internals {
    use crate::model::{Formulation, Model};
    use crate::simulation::RunResult;
    use crate::solve::{OutputGrid, SolverSettings};
    use crate::study::{Scenario, ScenarioError};

    pub use crate::dynamics::Workspace;

    /// z'' of `model` (passive cylinders only) at (z, z') into `out`, without allocating;
    /// false if M(z) is not positive definite.
    pub fn accelerations(
        model: &Model,
        z: &[f64],
        zdot: &[f64],
        ws: &mut Workspace,
        out: &mut [f64],
    ) -> bool {
        let inputs = crate::dynamics::DriveInputs::passive();
        model.accelerations(z, zdot, inputs, ws, out).is_ok()
    }

    /// A scenario set up once in one formulation with its drives as given, to integrate
    /// repeatedly with other solver settings.
    pub struct Case(crate::study::case::Case);

    impl Case {
        /// Set up `scenario` in `formulation`.
        pub fn new(scenario: &Scenario, formulation: Formulation) -> Result<Case, ScenarioError> {
            let prepared = scenario.prepare(&scenario.name)?;
            prepared
                .case(formulation, crate::study::case::Drives::AsGiven)
                .map(Case)
                .map_err(|source| ScenarioError::Setup {
                    origin: scenario.name.clone(),
                    source,
                })
        }

        /// Integrate over `grid` with `settings`.
        pub fn simulate(&self, grid: OutputGrid, settings: &SolverSettings) -> RunResult {
            self.0
                .simulate(grid, settings, &mut |_| {})
                .expect("a case is set up with its own state layout")
        }
    }
}
