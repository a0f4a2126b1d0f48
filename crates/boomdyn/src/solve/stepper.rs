//! Stepping an integration from one communication point to the next, for a master that holds
//! the inputs of x' = g(t, x) constant over each interval [t, t + h] and may change them in
//! between (co-simulation).
//!
//! The diffsol methods keep one solver alive across communication points. As long as the
//! inputs stay the same, it takes its own steps, which may reach past t + h, and the state at
//! t + h is read from the step's dense output: with inputs unchanged the steps are exactly those
//! of one [`super::Integrator::integrate`] run, however small h is. When the inputs change, the
//! solver is moved back to the communication point by the same dense output and its stored
//! derivative x' (the first stage of the next step) is evaluated anew with the new inputs;
//! while the inputs keep changing, steps stop at t + h instead, so that none is wasted. DOP853,
//! which is not a diffsol method, is restarted at every communication point from the state
//! reached (correct, but it pays the start-up of the step-size control every time).

use super::diffsol_backend::{build, translate, Counters, Equations};
use super::{
    integrator, Method, OdeSystem, OutputGrid, SolveError, SolverSettings, SolverStatistics,
};
use diffsol::{NalgebraLU, OdeEquations, OdeSolverMethod, OdeSolverStopReason, Op, Vector};
use std::rc::Rc;

/// An integration that advances to given times with the state reached in between.
pub(crate) trait Stepper {
    /// The communication time t reached (s).
    fn time(&self) -> f64;
    /// x at [`Stepper::time`].
    fn state(&self) -> &[f64];
    /// Advance to `t_end` > [`Stepper::time`] (s), ending exactly there. `inputs_changed`
    /// says whether g changed at the current time (the master set new inputs).
    fn advance(&mut self, t_end: f64, inputs_changed: bool) -> Result<(), SolveError>;
    /// Work done so far.
    fn statistics(&self) -> SolverStatistics;
    /// Let no step pass `t` (s), the end of the whole run, as [`super::Integrator::integrate`]
    /// stops its last step at the end of its grid (no effect on a restarting method, whose
    /// steps end at every communication point anyway).
    fn set_stop_time(&mut self, t: f64);
}

/// A stepper of `system` from x(`t0`) = `x0` with the concrete method of `settings`.
pub(crate) fn stepper(
    system: Rc<dyn OdeSystem>,
    t0: f64,
    x0: &[f64],
    settings: &SolverSettings,
) -> Result<Box<dyn Stepper>, SolveError> {
    match settings.method {
        Method::Dop853 | Method::Auto => Ok(Box::new(Restarting {
            system,
            t: t0,
            x: x0.to_vec(),
            settings: *settings,
            statistics: SolverStatistics::default(),
        })),
        method => Ok(Box::new(Persistent::new(system, t0, x0, settings, method)?)),
    }
}

/// The calls of one diffsol solver that stepping needs, whatever its method.
trait Core {
    fn step(&mut self) -> Result<OdeSolverStopReason<f64>, diffsol::DiffsolError>;
    fn set_stop_time(&mut self, t: f64) -> Result<(), diffsol::DiffsolError>;
    fn internal_time(&self) -> f64;
    fn interpolate(&self, t: f64, out: &mut [f64]) -> Result<(), diffsol::DiffsolError>;
    /// Move the solver back to `t` (within its last step) by its dense output.
    fn rewind(&mut self, t: f64) -> Result<(), diffsol::DiffsolError>;
    /// Overwrite the stored x' with `dy`.
    fn set_derivative(&mut self, dy: &[f64]);
    /// The stored x.
    fn current(&self, out: &mut [f64]);
    /// Work done so far, with the evaluations of g counted by `counters`.
    fn statistics(&self, counters: &Counters) -> SolverStatistics;
}

impl<'a, S: OdeSolverMethod<'a, Equations>> Core for S {
    fn step(&mut self) -> Result<OdeSolverStopReason<f64>, diffsol::DiffsolError> {
        OdeSolverMethod::step(self)
    }
    fn set_stop_time(&mut self, t: f64) -> Result<(), diffsol::DiffsolError> {
        OdeSolverMethod::set_stop_time(self, t)
    }
    fn internal_time(&self) -> f64 {
        self.state().t
    }
    fn interpolate(&self, t: f64, out: &mut [f64]) -> Result<(), diffsol::DiffsolError> {
        let y = OdeSolverMethod::interpolate(self, t)?;
        for (i, o) in out.iter_mut().enumerate() {
            *o = y.get_index(i);
        }
        Ok(())
    }
    fn rewind(&mut self, t: f64) -> Result<(), diffsol::DiffsolError> {
        self.state_mut_back(t)
    }
    fn set_derivative(&mut self, dy: &[f64]) {
        let state = self.state_mut();
        for (i, &d) in dy.iter().enumerate() {
            state.dy.set_index(i, d);
        }
    }
    fn current(&self, out: &mut [f64]) {
        let y = self.state().y;
        for (i, o) in out.iter_mut().enumerate() {
            *o = y.get_index(i);
        }
    }
    fn statistics(&self, counters: &Counters) -> SolverStatistics {
        let s = self.get_statistics();
        SolverStatistics {
            steps: s.number_of_steps,
            rejected_steps: s.number_of_error_test_failures,
            rhs_evaluations: counters.calls.get(),
            jacobian_products: counters.products.get(),
            jacobians: self.problem().eqn.rhs().statistics().number_of_matrix_evals,
            factorizations: s.number_of_linear_solver_setups,
            nonlinear_iterations: s.number_of_nonlinear_solver_iterations,
            nonlinear_failures: s.number_of_nonlinear_solver_fails,
            stiff_at: None,
        }
    }
}

type Problem = diffsol::OdeSolverProblem<Equations>;
type CoreBox<'a> = Box<dyn Core + 'a>;

self_cell::self_cell!(
    /// A diffsol problem and the solver that borrows it, kept together.
    struct Solver {
        owner: Problem,
        #[not_covariant]
        dependent: CoreBox,
    }
);

/// The solver of `method` (a diffsol one) on `problem`.
fn make(problem: &Problem, method: Method) -> Result<CoreBox<'_>, diffsol::DiffsolError> {
    type Lu = NalgebraLU<f64>;
    Ok(match method {
        Method::Bdf => Box::new(problem.bdf::<Lu>()?),
        Method::Esdirk34 => Box::new(problem.esdirk34::<Lu>()?),
        Method::TrBdf2 => Box::new(problem.tr_bdf2::<Lu>()?),
        Method::Tsit45 => Box::new(problem.tsit45()?),
        // Esdirk547; Auto and Dop853 never come here.
        _ => {
            let tableau = super::esdirk547::tableau();
            let state = problem.rk_state_and_consistent::<Lu>(&tableau)?;
            Box::new(problem.sdirk_solver::<Lu, _>(state, tableau)?)
        }
    })
}

/// A diffsol solver kept across communication points.
struct Persistent {
    system: Rc<dyn OdeSystem>,
    solver: Solver,
    counters: Rc<Counters>,
    /// The communication time reached (s); the solver's own time may be past it.
    t: f64,
    /// x(t).
    x: Vec<f64>,
    /// Whether the inputs changed at the previous communication point too: then steps stop at
    /// the next one.
    driven: bool,
    /// No step passes this time (s), if set.
    stop: Option<f64>,
    scratch: Vec<f64>,
}

impl Persistent {
    fn new(
        system: Rc<dyn OdeSystem>,
        t0: f64,
        x0: &[f64],
        settings: &SolverSettings,
        method: Method,
    ) -> Result<Persistent, SolveError> {
        let counters = Rc::new(Counters::default());
        let problem = build(system.clone(), t0, x0, settings, counters.clone()).map_err(|e| {
            SolveError::Solver {
                t: t0,
                message: e.to_string(),
            }
        })?;
        let solver = Solver::try_new(problem, |p| make(p, method))
            .map_err(|e| translate(e, t0, &*system))?;
        Ok(Persistent {
            scratch: vec![0.0; x0.len()],
            system,
            solver,
            counters,
            t: t0,
            x: x0.to_vec(),
            driven: false,
            stop: None,
        })
    }
}

impl Stepper for Persistent {
    fn time(&self) -> f64 {
        self.t
    }

    fn state(&self) -> &[f64] {
        &self.x
    }

    fn advance(&mut self, t_end: f64, inputs_changed: bool) -> Result<(), SolveError> {
        let system = &*self.system;
        let (t, x, scratch) = (self.t, &mut self.x, &mut self.scratch);
        let driven = inputs_changed && self.driven;
        self.driven = inputs_changed;
        let stop = self.stop;
        self.solver.with_dependent_mut(|_, solver| {
            let fail = |e, at| translate(e, at, system);
            if inputs_changed {
                // Back to the communication point with x' of the new inputs.
                if solver.internal_time() != t {
                    solver.rewind(t).map_err(|e| fail(e, t))?;
                }
                solver.current(x);
                system.rhs(t, x, scratch);
                if scratch.iter().any(|d| !d.is_finite()) {
                    return Err(system
                        .failure()
                        .map(|source| SolveError::System { t, source })
                        .unwrap_or(SolveError::NonFinite { t }));
                }
                solver.set_derivative(scratch);
            }
            // Steps stop at t_end while the master keeps changing the inputs, else at the end
            // of the run if one is set. (A stop time within rounding of the solver's time is
            // refused by diffsol; once reached, diffsol forgets it.)
            let ahead = |at: f64, solver: &CoreBox<'_>| {
                at - solver.internal_time() > 1e-12 * at.abs().max(1.0)
            };
            match (driven, stop) {
                (true, _) if ahead(t_end, solver) => {
                    solver.set_stop_time(t_end).map_err(|e| fail(e, t))?
                }
                (false, Some(stop)) if ahead(stop, solver) => {
                    solver.set_stop_time(stop).map_err(|e| fail(e, t))?
                }
                _ => {}
            }
            while solver.internal_time() < t_end {
                let before = solver.internal_time();
                solver.step().map_err(|e| fail(e, before))?;
            }
            let reached = solver.internal_time();
            if reached == t_end {
                solver.current(x);
            } else {
                solver.interpolate(t_end, x).map_err(|e| fail(e, reached))?;
            }
            if x.iter().any(|v| !v.is_finite()) {
                return Err(system
                    .failure()
                    .map(|source| SolveError::System { t: reached, source })
                    .unwrap_or(SolveError::NonFinite { t: reached }));
            }
            Ok(())
        })?;
        self.t = t_end;
        Ok(())
    }

    fn statistics(&self) -> SolverStatistics {
        let counters = &*self.counters;
        self.solver
            .with_dependent(|_, solver| solver.statistics(counters))
    }

    fn set_stop_time(&mut self, t: f64) {
        self.stop = Some(t);
    }
}

/// x' = g(t0 + s, x) in the time s since t0, for an integrator that starts at s = 0.
struct Shifted {
    system: Rc<dyn OdeSystem>,
    t0: f64,
}

impl OdeSystem for Shifted {
    fn dimension(&self) -> usize {
        self.system.dimension()
    }
    fn rhs(&self, s: f64, x: &[f64], dxdt: &mut [f64]) {
        self.system.rhs(self.t0 + s, x, dxdt)
    }
    fn jacobian_vector_product(&self, s: f64, x: &[f64], v: &[f64], jv: &mut [f64]) -> bool {
        self.system.jacobian_vector_product(self.t0 + s, x, v, jv)
    }
    fn failure(&self) -> Option<crate::dynamics::DynamicsError> {
        self.system.failure()
    }
}

/// An integrator started anew over every communication interval.
struct Restarting {
    system: Rc<dyn OdeSystem>,
    t: f64,
    x: Vec<f64>,
    settings: SolverSettings,
    statistics: SolverStatistics,
}

impl Stepper for Restarting {
    fn time(&self) -> f64 {
        self.t
    }

    fn state(&self) -> &[f64] {
        &self.x
    }

    fn advance(&mut self, t_end: f64, _inputs_changed: bool) -> Result<(), SolveError> {
        let h = t_end - self.t;
        let shifted = Rc::new(Shifted {
            system: self.system.clone(),
            t0: self.t,
        });
        let grid = OutputGrid {
            t_end: h,
            dt_out: h,
        };
        let x = &mut self.x;
        let mut last = x.clone();
        let outcome = integrator(self.settings.method).integrate(
            shifted,
            x,
            grid,
            &self.settings,
            &mut |_, xs| {
                last.copy_from_slice(xs);
                std::ops::ControlFlow::Continue(())
            },
        );
        let add = |total: &mut SolverStatistics, s: SolverStatistics| {
            total.steps += s.steps;
            total.rejected_steps += s.rejected_steps;
            total.rhs_evaluations += s.rhs_evaluations;
            total.jacobian_products += s.jacobian_products;
            total.jacobians += s.jacobians;
            total.factorizations += s.factorizations;
            total.nonlinear_iterations += s.nonlinear_iterations;
            total.nonlinear_failures += s.nonlinear_failures;
        };
        let t0 = self.t;
        match outcome {
            Ok(s) => {
                add(&mut self.statistics, s);
                x.copy_from_slice(&last);
                self.t = t_end;
                Ok(())
            }
            Err(f) => {
                add(&mut self.statistics, f.statistics);
                Err(shift_error(f.error, t0))
            }
        }
    }

    fn statistics(&self) -> SolverStatistics {
        self.statistics
    }

    fn set_stop_time(&mut self, _t: f64) {}
}

/// `error` of an integration in the time since `t0` with the absolute time (s).
fn shift_error(error: SolveError, t0: f64) -> SolveError {
    match error {
        SolveError::StepSizeTooSmall { t } => SolveError::StepSizeTooSmall { t: t0 + t },
        SolveError::TooManySteps { t, steps } => SolveError::TooManySteps { t: t0 + t, steps },
        SolveError::NonFinite { t } => SolveError::NonFinite { t: t0 + t },
        SolveError::System { t, source } => SolveError::System { t: t0 + t, source },
        SolveError::Solver { t, message } => SolveError::Solver { t: t0 + t, message },
        SolveError::Interrupted { t } => SolveError::Interrupted { t: t0 + t },
        SolveError::WallTime { t, limit } => SolveError::WallTime { t: t0 + t, limit },
    }
}
