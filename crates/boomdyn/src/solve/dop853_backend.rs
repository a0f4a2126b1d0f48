//! Dormand-Prince 8(5,3) from the `ode_solvers` crate behind [`Integrator`]: the explicit
//! method of choice for smooth, oscillatory, non-stiff problems at tight tolerances (the paper's
//! undamped booms). Its dense output is sampled on the output grid; the crate keeps the
//! samples in memory and hands them over when the integration ends (also on failure).

use super::{
    Integrator, OdeSystem, OutputGrid, SolveError, SolveFailure, SolverSettings, SolverStatistics,
};
use ode_solvers::dop_shared::{IntegrationError, OutputType};
use ode_solvers::{DVector, Dop853, System};
use std::cell::Cell;
use std::rc::Rc;

/// DOP853 behind [`Integrator`].
#[derive(Debug, Clone, Copy, Default)]
pub struct Dop853Integrator;

struct Adapter {
    system: Rc<dyn OdeSystem>,
    calls: Rc<Cell<usize>>,
    accepted: Rc<Cell<usize>>,
    non_finite: Rc<Cell<Option<f64>>>,
}

impl System<f64, DVector<f64>> for Adapter {
    fn system(&self, t: f64, y: &DVector<f64>, dy: &mut DVector<f64>) {
        self.calls.set(self.calls.get() + 1);
        self.system.rhs(t, y.as_slice(), dy.as_mut_slice());
        // Remember where the equations first failed (the crate then rejects steps until the
        // step size underflows; the error reported is this one).
        if self.non_finite.get().is_none() && dy.iter().any(|v| !v.is_finite()) {
            self.non_finite.set(Some(t));
        }
    }

    /// Called once per accepted step.
    fn solout(&mut self, _t: f64, _y: &DVector<f64>, _dy: &DVector<f64>) -> bool {
        self.accepted.set(self.accepted.get() + 1);
        false
    }
}

impl Integrator for Dop853Integrator {
    fn name(&self) -> &'static str {
        "dop853"
    }

    fn integrate(
        &self,
        system: Rc<dyn OdeSystem>,
        x0: &[f64],
        grid: OutputGrid,
        settings: &SolverSettings,
        observer: &mut dyn FnMut(f64, &[f64]),
    ) -> Result<SolverStatistics, SolveFailure> {
        let calls = Rc::new(Cell::new(0));
        let accepted = Rc::new(Cell::new(0));
        let non_finite = Rc::new(Cell::new(None));
        let make = |x_end: f64, dx: f64, y0: &[f64], t0: f64, out: OutputType| {
            let adapter = Adapter {
                system: system.clone(),
                calls: calls.clone(),
                accepted: accepted.clone(),
                non_finite: non_finite.clone(),
            };
            Dop853::from_param(
                adapter,
                t0,
                x_end,
                dx,
                DVector::from_column_slice(y0),
                settings.rtol,
                settings.atol,
                0.9,
                0.0,
                0.333,
                6.0,
                x_end - t0,
                0.0,
                u32::try_from(settings.max_steps).unwrap_or(u32::MAX),
                // Stiffness is not tested: the run should not end because of it.
                u32::MAX,
                out,
            )
        };
        // The crate's dense sample at the very end of an integration is unreliable (it is
        // interpolated with the clipped last step), so the dense run goes one interval past
        // t_end and every grid time inside is an interior sample.
        let mut solver = make(
            grid.t_end + grid.dt_out,
            grid.dt_out,
            x0,
            0.0,
            OutputType::Dense,
        );
        let outcome = solver.integrate();
        let samples = grid.len();
        let on_multiple = (grid.time(samples - 1) - (samples - 1) as f64 * grid.dt_out).abs()
            <= 1e-9 * grid.dt_out;
        let dense_samples = if on_multiple { samples } else { samples - 1 };
        let mut delivered = 0;
        let mut last = (0.0, x0.to_vec());
        for (t, y) in solver.x_out().iter().zip(solver.y_out()) {
            if delivered >= dense_samples || y.iter().any(|v| !v.is_finite()) {
                break;
            }
            // The crate advances its sample times by repeated addition; snap them to the grid.
            let tk = grid.time(delivered);
            let t = if (t - tk).abs() <= 1e-6 * grid.dt_out {
                tk
            } else {
                *t
            };
            observer(t, y.as_slice());
            last = (t, y.as_slice().to_vec());
            delivered += 1;
        }
        let mut outcome = if delivered == dense_samples {
            // Everything inside the grid is out: what happened beyond t_end does not matter.
            Ok(outcome.unwrap_or(ode_solvers::dop_shared::Stats {
                num_eval: 0,
                accepted_steps: 0,
                rejected_steps: 0,
            }))
        } else {
            outcome
        };
        if delivered == dense_samples && !on_multiple {
            // An end time off the sampling grid: integrate from the last sample to t_end and
            // take the end point of the accepted steps.
            let mut tail = make(
                grid.t_end,
                grid.t_end - last.0,
                &last.1,
                last.0,
                OutputType::Sparse,
            );
            match tail.integrate() {
                Ok(_) => {
                    if let Some(y) = tail
                        .y_out()
                        .last()
                        .filter(|y| y.iter().all(|v| v.is_finite()))
                    {
                        observer(grid.t_end, y.as_slice());
                        delivered += 1;
                    }
                }
                Err(e) => outcome = Err(e),
            }
        }
        // Steps and evaluations include the run past t_end (at most one output interval).
        let statistics = |rejected: u32| SolverStatistics {
            steps: accepted.get(),
            rejected_steps: rejected as usize,
            rhs_evaluations: calls.get(),
            ..Default::default()
        };
        let t_reached = if delivered > 0 {
            grid.time(delivered - 1)
        } else {
            0.0
        };
        match outcome {
            Ok(s) => {
                let st = statistics(s.rejected_steps);
                if let Some(t) = non_finite.get().filter(|_| delivered < samples) {
                    return Err(SolveFailure {
                        error: system
                            .failure()
                            .map(|reason| SolveError::System { t, reason })
                            .unwrap_or(SolveError::NonFinite { t }),
                        statistics: st,
                    });
                }
                if delivered < samples {
                    // The end was reached but the crate's last dense sample fell short of it.
                    return Err(SolveFailure {
                        error: SolveError::Solver {
                            t: t_reached,
                            message: format!("{delivered} of {samples} samples produced"),
                        },
                        statistics: st,
                    });
                }
                Ok(st)
            }
            Err(e) => {
                let st = statistics(0);
                let failed_at = non_finite.get();
                let error = match e {
                    // A step size underflow after a non-finite evaluation: report the cause.
                    IntegrationError::StepSizeUnderflow { x } if failed_at.is_some() => {
                        let t = failed_at.unwrap_or(x);
                        system
                            .failure()
                            .map(|reason| SolveError::System { t, reason })
                            .unwrap_or(SolveError::NonFinite { t })
                    }
                    IntegrationError::MaxNumStepReached { x, n_step } => SolveError::TooManySteps {
                        t: x,
                        steps: n_step as usize,
                    },
                    IntegrationError::StepSizeUnderflow { x } => {
                        SolveError::StepSizeTooSmall { t: x }
                    }
                    IntegrationError::StiffnessDetected { x } => SolveError::Solver {
                        t: x,
                        message: "the problem became stiff".into(),
                    },
                };
                Err(SolveFailure {
                    error,
                    statistics: st,
                })
            }
        }
    }
}
