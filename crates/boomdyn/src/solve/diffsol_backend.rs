//! The [`Integrator`] on top of the diffsol crate (BDF, ESDIRK34, ESDIRK5(4)7L[2]SA with our
//! tableau, TR-BDF2, Tsit45).
//!
//! diffsol forms the dense Newton Jacobian by calling a Jacobian-vector product once per column.
//! The product is the system's exact one ([`OdeSystem::jacobian_vector_product`]: one dual-number
//! evaluation of g per column for the arm) when it has one, else a forward difference
//!   J v ~ (g(t, x + eps v) - g(t, x)) / eps,   eps = sqrt(macheps) (1 + max |x_i|) / max |v_i|
//! (the first maximum over the i with v_i != 0),
//! with g(t, x) cached per Jacobian, so that one Jacobian costs n + 1 evaluations of g.

use super::{
    Integrator, Method, Observer, OdeSystem, OutputGrid, SolveError, SolveFailure, SolverSettings,
    SolverStatistics, WallClock,
};
use diffsol::error::OdeSolverError;
use diffsol::{
    Closure, ConstantClosure, DiffsolError, NalgebraLU, NalgebraMat, OdeBuilder, OdeEquations,
    OdeSolverEquations, OdeSolverMethod, OdeSolverProblem, OdeSolverStopReason, Op, UnitCallable,
    Vector, VectorCommon,
};
use std::cell::{Cell, RefCell};
use std::rc::Rc;

type Mat = NalgebraMat<f64>;
type Lu = NalgebraLU<f64>;
type RhsFn = Box<dyn Fn(&[f64], &[f64], f64, &mut [f64])>;
type JacFn = Box<dyn Fn(&[f64], &[f64], f64, &[f64], &mut [f64])>;
type InitFn = Box<dyn Fn(&[f64], f64, &mut [f64])>;
type Unit = UnitCallable<Mat>;
pub(super) type Equations = OdeSolverEquations<
    Mat,
    Closure<Mat, RhsFn, JacFn>,
    ConstantClosure<Mat, InitFn>,
    Unit,
    Unit,
    Unit,
>;

/// diffsol's methods behind [`Integrator`].
#[derive(Debug, Clone, Copy)]
pub struct DiffsolIntegrator {
    /// Which method.
    pub method: Method,
}

/// g(t, x) at the point where the current Jacobian is formed, and scratch for x + eps v.
struct JacobianCache {
    t: f64,
    x: Vec<f64>,
    g: Vec<f64>,
    shifted: Vec<f64>,
}

/// Evaluations of g (`calls`) and exact Jacobian-vector products (`products`) so far.
#[derive(Default)]
pub(super) struct Counters {
    pub calls: Cell<usize>,
    pub products: Cell<usize>,
}

/// The diffsol problem of `system` from x(`t0`) = `x0` (s).
pub(super) fn build(
    system: Rc<dyn OdeSystem>,
    t0: f64,
    x0: &[f64],
    settings: &SolverSettings,
    counters: Rc<Counters>,
) -> Result<OdeSolverProblem<Equations>, DiffsolError> {
    let n = system.dimension();
    let (sys, counter) = (system.clone(), counters.clone());
    let rhs: RhsFn = Box::new(move |x, _p, t, y| {
        counter.calls.set(counter.calls.get() + 1);
        sys.rhs(t, x, y)
    });
    let cache = RefCell::new(JacobianCache {
        t: f64::NAN,
        x: Vec::new(),
        g: vec![0.0; n],
        shifted: vec![0.0; n],
    });
    let jac: JacFn = Box::new(move |x, _p, t, v, jv| {
        let vmax = v.iter().fold(0.0f64, |a, b| a.max(b.abs()));
        if vmax == 0.0 {
            jv.fill(0.0);
            return;
        }
        if system.jacobian_vector_product(t, x, v, jv) {
            counters.products.set(counters.products.get() + 1);
            return;
        }
        let calls = &counters.calls;
        let mut c = cache.borrow_mut();
        let c = &mut *c;
        if c.t != t || c.x.as_slice() != x {
            calls.set(calls.get() + 1);
            system.rhs(t, x, &mut c.g);
            c.t = t;
            c.x.clear();
            c.x.extend_from_slice(x);
        }
        let scale = x
            .iter()
            .zip(v)
            .filter(|(_, vi)| **vi != 0.0)
            .fold(0.0f64, |a, (xi, _)| a.max(xi.abs()));
        let eps = f64::EPSILON.sqrt() * (1.0 + scale) / vmax;
        for i in 0..n {
            c.shifted[i] = x[i] + eps * v[i];
        }
        calls.set(calls.get() + 1);
        system.rhs(t, &c.shifted, jv);
        for i in 0..n {
            jv[i] = (jv[i] - c.g[i]) / eps;
        }
    });
    let x0 = x0.to_vec();
    let init: InitFn = Box::new(move |_p, _t, y| y.copy_from_slice(&x0));
    let mut problem = OdeBuilder::<Mat>::new()
        .t0(t0)
        .rtol(settings.rtol)
        .atol(vec![settings.atol])
        .rhs_implicit(rhs, jac)
        .init(init, n)
        .build()?;
    problem.ode_options.max_number_timesteps = settings.max_steps;
    Ok(problem)
}

pub(super) fn translate(e: DiffsolError, t: f64, system: &dyn OdeSystem) -> SolveError {
    if let Some(source) = system.failure() {
        return SolveError::System { t, source };
    }
    match e {
        DiffsolError::OdeSolverError(OdeSolverError::StepSizeTooSmall { time }) => {
            SolveError::StepSizeTooSmall { t: time }
        }
        DiffsolError::OdeSolverError(OdeSolverError::TooManyTimesteps { time, num_steps }) => {
            SolveError::TooManySteps {
                t: time,
                steps: num_steps,
            }
        }
        other => SolveError::Solver {
            t,
            message: other.to_string(),
        },
    }
}

/// Step to the end of the grid, interpolating every sample time inside each step.
fn run<'a, S: OdeSolverMethod<'a, Equations>>(
    solver: &mut S,
    grid: OutputGrid,
    system: &dyn OdeSystem,
    observer: Observer<'_>,
    clock: &WallClock,
) -> Result<(), SolveError> {
    let samples = grid.len();
    if observer(0.0, &solver.state().y.clone_as_vec()).is_break() {
        return Err(SolveError::Interrupted { t: 0.0 });
    }
    let mut k = 1;
    // The state at each sample time, written in place (no vector per sample).
    let mut sample = solver.state().y.clone();
    solver
        .set_stop_time(grid.t_end)
        .map_err(|e| translate(e, 0.0, system))?;
    while k < samples {
        let t_before = solver.state().t;
        clock.check(t_before)?;
        let reason = solver.step().map_err(|e| translate(e, t_before, system))?;
        let t = solver.state().t;
        let y = &solver.state().y;
        if (0..y.len()).any(|i| !y.get_index(i).is_finite()) {
            return Err(system
                .failure()
                .map(|source| SolveError::System { t, source })
                .unwrap_or(SolveError::NonFinite { t }));
        }
        let done = reason == OdeSolverStopReason::TstopReached;
        while k < samples && (grid.time(k) <= t || done) {
            let tk = grid.time(k).min(t);
            solver
                .interpolate_inplace(tk, &mut sample)
                .map_err(|e| translate(e, t, system))?;
            k += 1;
            if observer(tk, sample.inner().as_slice()).is_break() {
                return Err(SolveError::Interrupted { t: tk });
            }
        }
    }
    Ok(())
}

impl Integrator for DiffsolIntegrator {
    fn name(&self) -> &'static str {
        self.method.name()
    }

    fn integrate(
        &self,
        system: Rc<dyn OdeSystem>,
        x0: &[f64],
        grid: OutputGrid,
        settings: &SolverSettings,
        observer: Observer<'_>,
    ) -> Result<SolverStatistics, SolveFailure> {
        let counters = Rc::new(Counters::default());
        let fail = |error: SolveError| SolveFailure {
            error,
            statistics: SolverStatistics::default(),
        };
        let problem = build(system.clone(), 0.0, x0, settings, counters.clone()).map_err(|e| {
            fail(SolveError::Solver {
                t: 0.0,
                message: e.to_string(),
            })
        })?;
        macro_rules! drive {
            ($make:expr) => {{
                let mut solver = $make.map_err(|e| fail(translate(e, 0.0, &*system)))?;
                let result = run(
                    &mut solver,
                    grid,
                    &*system,
                    observer,
                    &WallClock::start(settings),
                );
                let s = solver.get_statistics();
                let op = solver.problem().eqn.rhs().statistics();
                let statistics = SolverStatistics {
                    steps: s.number_of_steps,
                    rejected_steps: s.number_of_error_test_failures,
                    rhs_evaluations: counters.calls.get(),
                    jacobian_products: counters.products.get(),
                    jacobians: op.number_of_matrix_evals,
                    factorizations: s.number_of_linear_solver_setups,
                    nonlinear_iterations: s.number_of_nonlinear_solver_iterations,
                    nonlinear_failures: s.number_of_nonlinear_solver_fails,
                    stiff_at: None,
                };
                match result {
                    Ok(()) => Ok(statistics),
                    Err(error) => Err(SolveFailure { error, statistics }),
                }
            }};
        }
        match self.method {
            Method::Bdf => drive!(problem.bdf::<Lu>()),
            Method::Esdirk34 => drive!(problem.esdirk34::<Lu>()),
            Method::Esdirk547 => {
                let tableau = super::esdirk547::tableau();
                drive!(problem
                    .rk_state_and_consistent::<Lu>(&tableau)
                    .and_then(|state| problem.sdirk_solver::<Lu, _>(state, tableau)))
            }
            Method::TrBdf2 => drive!(problem.tr_bdf2::<Lu>()),
            Method::Tsit45 => drive!(problem.tsit45()),
            Method::Dop853 | Method::Auto => Err(fail(SolveError::Solver {
                t: 0.0,
                message: "dop853 is not a diffsol method; use solve::integrator".into(),
            })),
        }
    }
}
