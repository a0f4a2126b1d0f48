//! boomdyn: flexible multibody dynamics of articulated booms.
//!
//! A planar chain of elastic booms in floating frames with Ritz modes, hydraulic cylinders with
//! Q = J^T F, a platform mass and gravity, after Hu et al., *Modeling and Simulation of
//! Folding-Boom Aerial Platform Vehicle Based on the Flexible Multi-body Dynamics*. The rigid
//! arm runs beside the flexible one, so that you see how far the platform strays from the
//! rigid prediction.
//!
//! # Where to start
//!
//! A case is a [`study::Scenario`]: the arm (booms, cylinders and their drives, platform,
//! gravity), the formulation, the initial state, the time span, the solver, and optionally a
//! manoeuvre and vibration control. Take a preset ([`study::Scenario::preset`], the list in
//! [`study::PRESETS`]), read a TOML file ([`io::read_scenario`],
//! [`study::Scenario::from_toml_str`]) or build one in code, then
//!
//! - [`study::run::run`] it against its rigid, ideally tracked twin, or
//!   [`study::run::compare`] the flexible arm with the rigid one (the seed's Figs. 3-6);
//! - [`study::modes::modes`]: the natural modes at a static equilibrium;
//! - [`study::control::control_study`]: input shaping and active damping of a manoeuvre;
//! - [`study::convergence::convergence_study`]: the same case with more and more modes;
//! - [`study::sweep::Study`] and [`io::run_study`]: a parameter study, parallel and resumable.
//!
//! A run gives [`simulation::RunResult`]: the samples as typed channels
//! ([`simulation::Results`]: time, boom angles and modal coordinates, platform position and
//! acceleration, cylinder lengths, forces and pressures, in SI units), the solver's statistics,
//! and the reason it stopped early, if it did (the samples up to then are kept). Errors are
//! typed and name the scenario field, the value and what is allowed. [`io`] writes the CSV and
//! JSON files and the figures of the command-line tool from these.
//!
//! ```
//! use boomdyn::study::{run::{compare, quiet}, Scenario};
//!
//! let mut scenario = Scenario::preset("hold")?;
//! scenario.time.t_end = 0.2; // s
//! let comparison = compare(&scenario, "preset hold", &mut quiet)?;
//! let flexible = &comparison.outcome.run.results;
//! let x = flexible.platform.x.last().unwrap();
//! println!("platform at x = {x:.4} m, {:.2e} m below the rigid arm's at most",
//!     comparison.deviations.max_py);
//! assert_eq!(flexible.time.len(), 401); // every 0.5 ms
//! assert!(comparison.deviations.max_q1_1 > 0.0); // the booms bend
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! # Layers
//!
//! The crate is built in layers, each using only the ones above it in this list (a test,
//! `tests/layers.rs`, reads every `crate::` path to keep it so):
//!
//! 1. [`model`]: booms, modes, cylinders, drives, platform as data, compiled once into a
//!    [`model::Model`].
//! 2. `dynamics` (crate-internal): the equations of motion: mass matrix, generalized forces,
//!    energy, hydraulic flows and states, generic over f64 and dual numbers.
//! 3. [`solve`]: the integrators behind one trait, their settings and statistics.
//! 4. [`control`]: what drives the cylinders in time: manoeuvres, motion profiles, input
//!    shapers, valve commands, active damping.
//! 5. [`simulation`]: one run of a compiled model with its drives: typed results.
//! 6. [`analysis`]: statics, equilibria, linearization and natural modes, frequency maps,
//!    flexible-against-rigid metrics.
//! 7. [`study`]: a scenario validated, set up and run, compared with its rigid twin, the control
//!    study, the convergence study and parameter sweeps.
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

pub use dynamics::hydraulics::RestStateError;
pub use dynamics::DynamicsError;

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

    /// z'' of `model` at (z, z') into `out`, without allocating; false if a cylinder is not
    /// passive or M(z) is not positive definite.
    pub fn accelerations(
        model: &Model,
        z: &[f64],
        zdot: &[f64],
        ws: &mut Workspace,
        out: &mut [f64],
    ) -> bool {
        // Driven cylinders need their drive inputs, which this entry does not take.
        if !model.cylinders.iter().all(|c| c.drive.is_passive()) {
            return false;
        }
        let inputs = crate::dynamics::DriveInputs::passive();
        model.accelerations(z, zdot, inputs, ws, out).is_ok()
    }

    /// Switch the specialized programs of the right-hand side (`dynamics::program`) on or off
    /// for simulations set up from now on (on by default; `BOOMDYN_RHS=generic` starts off).
    pub fn set_programs(on: bool) {
        crate::dynamics::program::set_enabled(on);
    }

    /// The program of `model`'s accelerations, traced at (z, z'), as a function that writes z''
    /// at a state into `out` (false if a guard hands the state back to the generic code, or
    /// the model has no program): the specialized counterpart of [`accelerations`], for the
    /// benchmarks. None if the model has no program.
    pub fn program(model: &Model, z: &[f64], zdot: &[f64]) -> Option<ProgramAccelerations> {
        let inputs = crate::dynamics::DriveInputs::passive();
        let program = crate::dynamics::program::Program::trace(model, z, zdot, inputs).ok()?;
        let mut registers = program.registers();
        let mut cylinders = Workspace::new(model).cylinders;
        Some(Box::new(move |z: &[f64], zdot: &[f64], out: &mut [f64]| {
            program.accelerations(z, zdot, inputs, &mut registers, out, &mut cylinders)
        }))
    }

    /// z'' at (z, z') into the last argument, from a program ([`program`]).
    pub type ProgramAccelerations = Box<dyn FnMut(&[f64], &[f64], &mut [f64]) -> bool>;

    /// DOP853 on uncoupled undamped oscillators q_i'' = -w_i^2 q_i (w_i = 2 pi f_i, f_i in Hz,
    /// from q_i = 1e-3, q_i' = 0) over `grid` with `settings`: a right-hand side of a few
    /// operations, so that the time is the method's own (its stage sums, error estimate,
    /// dense output and samples). The samples are summed so that none is left out; returns
    /// the statistics and that sum.
    pub fn dop853_oscillators(
        frequencies: &[f64],
        grid: OutputGrid,
        settings: &SolverSettings,
    ) -> (crate::solve::SolverStatistics, f64) {
        use crate::solve::{Integrator, OdeSystem};
        struct Oscillators(Vec<f64>);
        impl OdeSystem for Oscillators {
            fn dimension(&self) -> usize {
                2 * self.0.len()
            }
            fn rhs(&self, _t: f64, x: &[f64], dxdt: &mut [f64]) {
                let n = self.0.len();
                for (i, w2) in self.0.iter().enumerate() {
                    dxdt[i] = x[n + i];
                    dxdt[n + i] = -w2 * x[i];
                }
            }
        }
        let w2: Vec<f64> = (frequencies.iter())
            .map(|f| (2.0 * std::f64::consts::PI * f).powi(2))
            .collect();
        let n = w2.len();
        let x0: Vec<f64> = (0..2 * n).map(|i| if i < n { 1e-3 } else { 0.0 }).collect();
        let mut sum = 0.0;
        let statistics = crate::solve::Dop853Integrator
            .integrate(
                std::rc::Rc::new(Oscillators(w2)),
                &x0,
                grid,
                settings,
                &mut |_, x| {
                    sum += x[0];
                    std::ops::ControlFlow::Continue(())
                },
            )
            .expect("undamped oscillators integrate");
        (statistics, sum)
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
                .simulate(grid, settings, &mut crate::simulation::unobserved)
                .expect("a case is set up with its own state layout")
        }
    }
}
