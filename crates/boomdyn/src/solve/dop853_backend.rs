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
    non_finite: Rc<Cell<Option<f64>>>,
}

impl System<f64, DVector<f64>> for Adapter {
    fn system(&self, t: f64, y: &DVector<f64>, dy: &mut DVector<f64>) {
        self.calls.set(self.calls.get() + 1);
        self.system.rhs(t, y.as_slice(), dy.as_mut_slice());
    }

    fn solout(&mut self, t: f64, y: &DVector<f64>, _dy: &DVector<f64>) -> bool {
        // Stop at the first non-finite state instead of stepping on with NaN.
        if y.iter().any(|v| !v.is_finite()) {
            self.non_finite.set(Some(t));
            return true;
        }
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
        let non_finite = Rc::new(Cell::new(None));
        let adapter = Adapter {
            system: system.clone(),
            calls: calls.clone(),
            non_finite: non_finite.clone(),
        };
        let mut solver = Dop853::from_param(
            adapter,
            0.0,
            grid.t_end,
            grid.dt_out,
            DVector::from_column_slice(x0),
            settings.rtol,
            settings.atol,
            0.9,
            0.0,
            0.333,
            6.0,
            grid.t_end,
            0.0,
            u32::try_from(settings.max_steps).unwrap_or(u32::MAX),
            // Stiffness is not tested: the run should not end because of it.
            u32::MAX,
            OutputType::Dense,
        );
        let outcome = solver.integrate();
        // The crate advances its sample times by repeated addition; snap them to the grid.
        let samples = grid.len();
        let mut delivered = 0;
        for (t, y) in solver.x_out().iter().zip(solver.y_out()) {
            if delivered >= samples || y.iter().any(|v| !v.is_finite()) {
                break;
            }
            let tk = grid.time(delivered);
            let t = if (t - tk).abs() <= 1e-6 * grid.dt_out {
                tk
            } else {
                *t
            };
            observer(t, y.as_slice());
            delivered += 1;
        }
        let statistics = |accepted: u32, rejected: u32| SolverStatistics {
            steps: accepted as usize,
            rejected_steps: rejected as usize,
            rhs_evaluations: calls.get(),
            ..Default::default()
        };
        let t_reached = solver.x_out().last().copied().unwrap_or(0.0);
        match outcome {
            Ok(s) => {
                let st = statistics(s.accepted_steps, s.rejected_steps);
                if let Some(t) = non_finite.get() {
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
                let st = statistics(0, 0);
                let error = match e {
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
