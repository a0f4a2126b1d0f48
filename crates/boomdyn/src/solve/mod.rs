//! Time integration behind a small trait, so that methods can be swapped and compared.
//!
//! The equations of motion are handed over as a first-order system x' = g(t, x) with
//! x = [z, z'] and g = [z', M(z)^-1 f(z, z', t)] (the seed's eq. 14 with the mass matrix solved
//! inside g: its M(y) depends on the state, which diffsol's mass closure cannot take).
//! Output is sampled on a fixed grid k * dt_out by the method's dense output, never by
//! shortening steps.

mod diffsol_backend;
mod dop853_backend;
mod esdirk547;
mod lockstep;
mod stepper;

pub(crate) use diffsol_backend::DiffsolIntegrator;
pub(crate) use dop853_backend::{integrate_pair as dop853_pair, Dop853Integrator};
pub(crate) use lockstep::PairedRhs;
pub(crate) use stepper::{stepper, Stepper};

use crate::dynamics::DynamicsError;
use serde::{Deserialize, Serialize};
use std::ops::ControlFlow;
use std::rc::Rc;

/// A first-order system x' = g(t, x).
pub(crate) trait OdeSystem {
    /// Dimension of x.
    fn dimension(&self) -> usize;
    /// Evaluate g(t, x) into `dxdt`. A failure (singular mass matrix, say) fills `dxdt` with NaN
    /// and is kept for [`OdeSystem::failure`].
    fn rhs(&self, t: f64, x: &[f64], dxdt: &mut [f64]);
    /// The product J v of the Jacobian J = dg/dx at (t, x) with `v`, exact, into `jv`; false
    /// if the system does not provide it, and the caller falls back to differences of g. A
    /// failed evaluation fills `jv` with NaN and is kept for [`OdeSystem::failure`].
    fn jacobian_vector_product(&self, t: f64, x: &[f64], v: &[f64], jv: &mut [f64]) -> bool {
        let _ = (t, x, v, jv);
        false
    }
    /// Why the last evaluation failed, if it did.
    fn failure(&self) -> Option<DynamicsError> {
        None
    }
}

/// Integration methods.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// Variable-order BDF (orders 1-5, NDF-style like ode15s), Newton with a dense LU: stiff.
    /// Chosen per run by [`Method::resolve`] from the smallest structural damping ratio zeta of
    /// the booms with modes: `dop853` below 1 % (the paper's undamped booms: the vibrations
    /// persist and must be resolved, and the explicit 8th-order method needs the fewest
    /// evaluations), `esdirk547` from 1 % (L-stable and fifth order, steps over the decaying
    /// high modes; BDF of order > 2 is unstable near the imaginary axis where lightly damped
    /// modes sit), `bdf` from 10 % and for a rigid arm (smooth motion, long steps). Measured in
    /// `docs/solver.md`; the choice is reported.
    #[default]
    Auto,
    /// Variable-order BDF (orders 1-5) from diffsol, Newton with a dense LU: stiff. Orders
    /// above 2 are not stable near the imaginary axis, so lightly damped vibrations hold it
    /// back.
    Bdf,
    /// ESDIRK 3(4), L-stable singly diagonally implicit Runge-Kutta: stiff.
    Esdirk34,
    /// `ESDIRK5(4)7L[2]SA` (Kennedy & Carpenter 2016), fifth order, L-stable, stiffly accurate,
    /// with a fourth-order dense output: stiff, for tight errors on damped booms.
    Esdirk547,
    /// TR-BDF2, second order, L-stable: stiff.
    TrBdf2,
    /// Tsitouras 5(4) explicit Runge-Kutta: non-stiff.
    Tsit45,
    /// Dormand-Prince 8(5,3) explicit Runge-Kutta (after Hairer's DOP853): non-stiff,
    /// high order, for tight tolerances on undamped vibrations.
    Dop853,
}

impl Method {
    /// Name used in files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Method::Auto => "auto",
            Method::Bdf => "bdf",
            Method::Esdirk34 => "esdirk34",
            Method::Esdirk547 => "esdirk547",
            Method::TrBdf2 => "tr-bdf2",
            Method::Tsit45 => "tsit45",
            Method::Dop853 => "dop853",
        }
    }

    /// The concrete method for a model whose smallest modal damping ratio among booms with
    /// modes is `min_damping_ratio` (`None` for a rigid arm); see [`Method::Auto`].
    pub fn resolve(self, min_damping_ratio: Option<f64>) -> Method {
        match (self, min_damping_ratio) {
            (Method::Auto, None) => Method::Bdf,
            (Method::Auto, Some(z)) if z >= 0.1 => Method::Bdf,
            (Method::Auto, Some(z)) if z >= 0.01 => Method::Esdirk547,
            (Method::Auto, Some(_)) => Method::Dop853,
            (m, _) => m,
        }
    }

    /// All concrete methods.
    pub const ALL: [Method; 6] = [
        Method::Bdf,
        Method::Esdirk34,
        Method::Esdirk547,
        Method::TrBdf2,
        Method::Tsit45,
        Method::Dop853,
    ];
}

impl std::str::FromStr for Method {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Method::ALL
            .into_iter()
            .chain([Method::Auto])
            .find(|m| m.name() == s)
            .ok_or_else(|| {
                // The names from the list itself, so that a new method cannot be left out.
                let names: Vec<String> = [Method::Auto]
                    .into_iter()
                    .chain(Method::ALL)
                    .map(|m| format!("\"{}\"", m.name()))
                    .collect();
                format!("method = \"{s}\": expected one of {}", names.join(", "))
            })
    }
}

/// Error-control settings of one run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolverSettings {
    /// Integration method.
    #[serde(default)]
    pub method: Method,
    /// Relative tolerance of the local error.
    pub rtol: f64,
    /// Absolute tolerance of the local error, for every state (rad, m, rad/s, m/s).
    pub atol: f64,
    /// Upper bound on the number of steps, after which the run stops with an error.
    #[serde(default = "default_max_steps")]
    pub max_steps: usize,
    /// Upper bound on the wall time of the integration (s), after which the run stops with an
    /// error like `max_steps` (the samples up to then kept); none by default.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_wall_time: Option<f64>,
}

fn default_max_steps() -> usize {
    10_000_000
}

impl Default for SolverSettings {
    fn default() -> Self {
        SolverSettings {
            method: Method::Auto,
            rtol: 1e-6,
            atol: 1e-9,
            max_steps: default_max_steps(),
            max_wall_time: None,
        }
    }
}

/// Work done by a solver.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct SolverStatistics {
    /// Accepted steps.
    pub steps: usize,
    /// Steps rejected by the error test.
    pub rejected_steps: usize,
    /// Evaluations of g(t, x), including those that form Jacobians by differences (not the
    /// exact products of `jacobian_products`, which cost about 1.5 evaluations each).
    pub rhs_evaluations: usize,
    /// Exact Jacobian-vector products J v (one dual-number evaluation of g each), which form the
    /// Jacobians when the system provides them (`OdeSystem::jacobian_vector_product`).
    #[serde(default)]
    pub jacobian_products: usize,
    /// Jacobian evaluations.
    pub jacobians: usize,
    /// LU factorizations of the Newton matrix.
    pub factorizations: usize,
    /// Newton iterations.
    pub nonlinear_iterations: usize,
    /// Newton convergence failures.
    pub nonlinear_failures: usize,
    /// The time (s) from which an explicit method found its step size held by stability rather
    /// than accuracy (Hairer's stiffness test of DOP853): a stiff method (`bdf`, `esdirk547`)
    /// is then likely faster. `None` when not detected or not tested.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stiff_at: Option<f64>,
}

/// Why an integration stopped early.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SolveError {
    /// The step size underflowed.
    #[error("step size became too small at t = {t} s")]
    StepSizeTooSmall {
        /// Time reached (s).
        t: f64,
    },
    /// The step budget ran out.
    #[error("reached the maximum of {steps} steps at t = {t} s (raise solver.max_steps)")]
    TooManySteps {
        /// Time reached (s).
        t: f64,
        /// Steps taken.
        steps: usize,
    },
    /// The state became NaN or infinite.
    #[error("the state became non-finite at t = {t} s")]
    NonFinite {
        /// Time reached (s).
        t: f64,
    },
    /// The equations could not be evaluated.
    #[error("the equations failed at t = {t} s: {source}")]
    System {
        /// Time reached (s).
        t: f64,
        /// Why.
        source: DynamicsError,
    },
    /// The wall-time budget ran out.
    #[error(
        "stopped by the wall-time limit of {limit} s at t = {t} s (raise solver.max_wall_time)"
    )]
    WallTime {
        /// Time reached (s).
        t: f64,
        /// The limit (s).
        limit: f64,
    },
    /// The observer asked to stop (an interruption: Ctrl-C, a cancelled job).
    #[error("interrupted at t = {t} s")]
    Interrupted {
        /// Time of the last sample delivered (s).
        t: f64,
    },
    /// Any other solver error.
    #[error("the solver failed at t = {t} s: {message}")]
    Solver {
        /// Time reached (s).
        t: f64,
        /// The solver's message.
        message: String,
    },
}

impl SolveError {
    /// Time reached when the solver stopped (s).
    pub fn time_reached(&self) -> f64 {
        match self {
            SolveError::StepSizeTooSmall { t }
            | SolveError::TooManySteps { t, .. }
            | SolveError::NonFinite { t }
            | SolveError::System { t, .. }
            | SolveError::Interrupted { t }
            | SolveError::WallTime { t, .. }
            | SolveError::Solver { t, .. } => *t,
        }
    }
}

/// A failed integration: the error and the work done until then. The samples delivered to the
/// observer before the failure are valid.
#[derive(Debug, Clone, PartialEq)]
pub struct SolveFailure {
    /// What went wrong, with the time reached.
    pub error: SolveError,
    /// Work done until then.
    pub statistics: SolverStatistics,
}

/// The output grid: samples at t = 0, dt_out, 2 dt_out, ... up to and including t_end.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OutputGrid {
    /// End time (s).
    pub t_end: f64,
    /// Sampling interval (s).
    pub dt_out: f64,
}

impl OutputGrid {
    /// Number of samples, t = 0 and t_end included.
    pub fn len(&self) -> usize {
        let n = (self.t_end / self.dt_out * (1.0 + 1e-12)).floor() as usize;
        let last = n as f64 * self.dt_out;
        if (self.t_end - last) > 1e-9 * self.dt_out {
            n + 2
        } else {
            n + 1
        }
    }

    /// Whether the grid is empty (never: t = 0 is always a sample).
    pub fn is_empty(&self) -> bool {
        false
    }

    /// The k-th sample time (s); the last one is t_end exactly.
    pub fn time(&self, k: usize) -> f64 {
        if k + 1 >= self.len() {
            self.t_end
        } else {
            k as f64 * self.dt_out
        }
    }
}

/// The wall-time budget of one integration ([`SolverSettings::max_wall_time`]), started when
/// the integration starts.
pub(crate) struct WallClock {
    start: std::time::Instant,
    limit: Option<f64>,
}

impl WallClock {
    /// Start the clock of `settings`.
    pub(crate) fn start(settings: &SolverSettings) -> WallClock {
        WallClock {
            start: std::time::Instant::now(),
            limit: settings.max_wall_time,
        }
    }

    /// `Err(WallTime)` at time `t` once the budget is spent.
    pub(crate) fn check(&self, t: f64) -> Result<(), SolveError> {
        match self.limit {
            Some(limit) if self.start.elapsed().as_secs_f64() > limit => {
                Err(SolveError::WallTime { t, limit })
            }
            _ => Ok(()),
        }
    }
}

/// Receives every sample (t, x) in order; `ControlFlow::Break` stops the integration there
/// with [`SolveError::Interrupted`] (the sample it was given stays valid).
pub(crate) type Observer<'a> = &'a mut dyn FnMut(f64, &[f64]) -> ControlFlow<()>;

/// An integration method that advances x' = g(t, x) from t = 0 and reports samples.
pub(crate) trait Integrator {
    /// Name for reports.
    fn name(&self) -> &'static str;
    /// Integrate from x(0) = `x0` over `grid`, calling `observer(t, x)` at every sample time in
    /// order (t = 0 first) until it breaks. On failure the samples already delivered stay valid.
    fn integrate(
        &self,
        system: Rc<dyn OdeSystem>,
        x0: &[f64],
        grid: OutputGrid,
        settings: &SolverSettings,
        observer: Observer<'_>,
    ) -> Result<SolverStatistics, SolveFailure>;
}

/// The integrator for a method.
/// Whether every entry of `v` is finite, without a branch per entry (`&`, not `&&`): the test
/// runs on every state and every evaluation, nearly always true.
pub(crate) fn all_finite(v: &[f64]) -> bool {
    v.iter().fold(true, |all, x| all & x.is_finite())
}

pub(crate) fn integrator(method: Method) -> Box<dyn Integrator> {
    match method {
        Method::Dop853 | Method::Auto => Box::new(Dop853Integrator),
        method => Box::new(DiffsolIntegrator { method }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::cell::Cell;

    /// `all_finite` is false with NaN or an infinity at any place and true for the extremes of
    /// the finite numbers (the largest, the smallest subnormal, -0).
    #[test]
    fn all_finite_finds_any_nonfinite_entry() {
        let finite = [
            f64::MAX,
            -f64::MAX,
            5e-324,
            -0.0,
            0.0,
            1.0,
            f64::MIN_POSITIVE,
        ];
        assert!(all_finite(&finite) && all_finite(&[]));
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            for at in 0..finite.len() {
                let mut v = finite;
                v[at] = bad;
                assert!(!all_finite(&v), "{bad} at {at}");
            }
        }
    }

    /// Statistics written before `jacobian_products` existed still read, with none counted.
    #[test]
    fn statistics_without_jacobian_products_still_parse() {
        let old = r#"{"steps": 3, "rejected_steps": 0, "rhs_evaluations": 40, "jacobians": 1,
            "factorizations": 2, "nonlinear_iterations": 5, "nonlinear_failures": 0}"#;
        let s: SolverStatistics = serde_json::from_str(old).unwrap();
        assert_eq!((s.steps, s.jacobians, s.jacobian_products), (3, 1, 0));
    }

    struct Oscillator {
        omega: f64,
        calls: Cell<usize>,
    }
    impl OdeSystem for Oscillator {
        fn dimension(&self) -> usize {
            2
        }
        fn rhs(&self, _t: f64, x: &[f64], dxdt: &mut [f64]) {
            self.calls.set(self.calls.get() + 1);
            dxdt[0] = x[1];
            dxdt[1] = -self.omega * self.omega * x[0];
        }
    }

    #[test]
    fn auto_picks_by_the_smallest_damping_ratio_and_concrete_methods_stay() {
        assert_eq!(Method::Auto.resolve(None), Method::Bdf);
        assert_eq!(Method::Auto.resolve(Some(0.0)), Method::Dop853);
        assert_eq!(Method::Auto.resolve(Some(0.02)), Method::Esdirk547);
        assert_eq!(Method::Auto.resolve(Some(0.3)), Method::Bdf);
        for m in Method::ALL {
            assert_eq!(m.resolve(Some(0.0)), m);
            assert_eq!(m.name().parse::<Method>(), Ok(m));
        }
        assert_eq!("auto".parse::<Method>(), Ok(Method::Auto));
        assert!("rk4"
            .parse::<Method>()
            .unwrap_err()
            .contains("expected one of"));
    }

    #[test]
    fn output_grid_ends_exactly_at_t_end() {
        let g = OutputGrid {
            t_end: 1.0,
            dt_out: 0.1,
        };
        assert_eq!(g.len(), 11);
        assert_eq!(g.time(10), 1.0);
        let g = OutputGrid {
            t_end: 1.05,
            dt_out: 0.1,
        };
        assert_eq!(g.len(), 12);
        assert_eq!(g.time(11), 1.05);
        assert!((g.time(10) - 1.0).abs() < 1e-15);
    }

    /// Run `method` on the 5 Hz oscillator x = cos(w t) from 0 to `grid.t_end`: the statistics,
    /// the largest sample error, the number of samples and the evaluations the system counted.
    fn oscillator_run(
        method: Method,
        rtol: f64,
        atol: f64,
        grid: OutputGrid,
    ) -> (SolverStatistics, f64, usize, usize) {
        let omega = 2.0 * std::f64::consts::PI * 5.0;
        let sys = Rc::new(Oscillator {
            omega,
            calls: Cell::new(0),
        });
        let settings = SolverSettings {
            method,
            rtol,
            atol,
            ..Default::default()
        };
        let mut max_err: f64 = 0.0;
        let mut samples = 0;
        let stats = integrator(method)
            .integrate(sys.clone(), &[1.0, 0.0], grid, &settings, &mut |t, x| {
                samples += 1;
                max_err = max_err.max((x[0] - (omega * t).cos()).abs());
                ControlFlow::Continue(())
            })
            .unwrap();
        (stats, max_err, samples, sys.calls.get())
    }

    /// Every method reproduces x = cos(w t) of a 5 Hz oscillator over 10 periods; the global
    /// error bound is 1e4 rtol: a per-step tolerance accumulates over the ~1e2..1e3 steps taken.
    #[test]
    fn every_method_integrates_a_harmonic_oscillator() {
        for method in Method::ALL {
            let grid = OutputGrid {
                t_end: 2.0,
                dt_out: 0.01,
            };
            let (stats, max_err, samples, calls) = oscillator_run(method, 1e-8, 1e-10, grid);
            assert_eq!(samples, 201, "{method:?}");
            assert!(max_err < 1e-4, "{method:?}: error {max_err}");
            assert_eq!(stats.rhs_evaluations, calls, "{method:?}");
            assert!(stats.steps > 10);
        }
    }

    /// Steps and largest sample error of `method` on the 5 Hz oscillator over 1 s at `rtol`,
    /// sampled off any step's end (every 3.7 ms), so that the dense output is in the error.
    fn oscillator_work(method: Method, rtol: f64) -> (f64, f64) {
        let grid = OutputGrid {
            t_end: 1.0,
            dt_out: 0.0037,
        };
        let (stats, max_err, _, _) = oscillator_run(method, rtol, rtol * 1e-3, grid);
        (stats.steps as f64, max_err)
    }

    /// The orders seen in use: the slope of log(error) over log(steps) across rtol 1e-5 to
    /// 1e-9, samples (dense output) included. ESDIRK5(4)7L[2]SA must show about -5 and
    /// ESDIRK34 about -3, so the test tells the orders apart. Measured -4.91 (123 to 651 steps)
    /// and -3.18 (404 to 4267); the bound 0.5 allows such pre-asymptotic drift of an adaptive
    /// run and still keeps the two orders, 2 apart, distinct. It also guards the dense output:
    /// with diffsol's cubic Hermite fallback instead of the derived one, esdirk547 shows -4.15
    /// (and 17 times the error at rtol 1e-5) and fails.
    #[test]
    fn the_implicit_methods_converge_at_their_orders() {
        for (method, expected) in [(Method::Esdirk547, 5.0), (Method::Esdirk34, 3.0)] {
            let (n1, e1) = oscillator_work(method, 1e-5);
            let (n2, e2) = oscillator_work(method, 1e-9);
            let slope = (e2 / e1).ln() / (n2 / n1).ln();
            assert!((slope + expected).abs() < 0.5, "{method:?}: slope {slope}");
        }
    }

    /// The last sample is as accurate as the others, on and off the sampling grid (the DOP853
    /// crate's own last dense sample is not, which this guards against): a 40 Hz oscillator
    /// whose final error may not exceed twice the largest error of the earlier samples.
    #[test]
    fn the_final_sample_is_as_accurate_as_the_others_for_every_method() {
        let omega = 2.0 * std::f64::consts::PI * 40.0;
        for method in Method::ALL {
            for t_end in [1.0, 1.0037] {
                let sys = Rc::new(Oscillator {
                    omega,
                    calls: Cell::new(0),
                });
                let settings = SolverSettings {
                    method,
                    rtol: 1e-10,
                    atol: 1e-12,
                    ..Default::default()
                };
                let mut errors = Vec::new();
                let mut last_t = 0.0;
                let grid = OutputGrid {
                    t_end,
                    dt_out: 0.01,
                };
                integrator(method)
                    .integrate(sys, &[1.0, 0.0], grid, &settings, &mut |t, x| {
                        last_t = t;
                        errors.push((x[0] - (omega * t).cos()).abs());
                        ControlFlow::Continue(())
                    })
                    .unwrap();
                assert_eq!(last_t, t_end, "{method:?}");
                let last = errors.pop().unwrap();
                let interior = errors.iter().copied().fold(0.0, f64::max);
                assert!(
                    last <= 2.0 * interior + 1e-9,
                    "{method:?}, t_end = {t_end}: final error {last:e}, earlier up to {interior:e}"
                );
            }
        }
    }

    /// x' = x cos t: x = exp(sin t), a time-dependent right-hand side (every stage must be
    /// evaluated at its own time; a stage at the wrong time shows as an O(h) error).
    struct Periodic;
    impl OdeSystem for Periodic {
        fn dimension(&self) -> usize {
            1
        }
        fn rhs(&self, t: f64, x: &[f64], dxdt: &mut [f64]) {
            dxdt[0] = x[0] * t.cos();
        }
    }

    /// Every method follows exp(sin t) over 10 s, samples included, within 1e3 rtol (the same
    /// accumulation argument as for the oscillator, over fewer steps).
    #[test]
    fn every_method_integrates_a_time_dependent_right_hand_side() {
        for method in Method::ALL {
            let settings = SolverSettings {
                method,
                rtol: 1e-9,
                atol: 1e-12,
                ..Default::default()
            };
            let mut max_err: f64 = 0.0;
            integrator(method)
                .integrate(
                    Rc::new(Periodic),
                    &[1.0],
                    OutputGrid {
                        t_end: 10.0,
                        dt_out: 0.05,
                    },
                    &settings,
                    &mut |t, x| {
                        max_err = max_err.max((x[0] - t.sin().exp()).abs());
                        ControlFlow::Continue(())
                    },
                )
                .unwrap();
            assert!(
                max_err < 1e3 * 1e-9 * 1f64.exp(),
                "{method:?}: error {max_err:e}"
            );
        }
    }

    /// A harmonic oscillator whose right-hand side returns NaN once, at evaluation `at`.
    struct Glitch {
        at: usize,
        calls: Cell<usize>,
    }
    impl OdeSystem for Glitch {
        fn dimension(&self) -> usize {
            2
        }
        fn rhs(&self, _t: f64, x: &[f64], dxdt: &mut [f64]) {
            let k = self.calls.get();
            self.calls.set(k + 1);
            dxdt[0] = x[1];
            dxdt[1] = -100.0 * x[0];
            if k == self.at {
                dxdt[1] = f64::NAN;
            }
        }
    }

    /// Whichever evaluation fails (a stage, the end-of-step one or a dense-output stage), no
    /// non-finite sample reaches the observer, and the run either recovers by rejecting the
    /// step or reports the failure.
    #[test]
    fn a_single_failed_evaluation_never_produces_a_non_finite_sample() {
        for method in [Method::Dop853, Method::Tsit45, Method::Bdf] {
            for at in 2..200 {
                let sys = Rc::new(Glitch {
                    at,
                    calls: Cell::new(0),
                });
                let mut bad = 0;
                let _ = integrator(method).integrate(
                    sys,
                    &[1.0, 0.0],
                    OutputGrid {
                        t_end: 1.0,
                        dt_out: 0.001,
                    },
                    &SolverSettings::default(),
                    &mut |_, x| {
                        bad += x.iter().filter(|v| !v.is_finite()).count();
                        ControlFlow::Continue(())
                    },
                );
                assert_eq!(bad, 0, "{method:?}, NaN at evaluation {at}");
            }
        }
    }

    /// An observer that breaks stops every method at that sample, with the time reached, the
    /// samples before it delivered and nothing after it.
    #[test]
    fn an_observer_that_breaks_interrupts_every_method_at_its_sample() {
        for method in Method::ALL {
            let sys = Rc::new(Oscillator {
                omega: 2.0,
                calls: Cell::new(0),
            });
            let mut seen = Vec::new();
            let failure = integrator(method)
                .integrate(
                    sys,
                    &[1.0, 0.0],
                    OutputGrid {
                        t_end: 2.0,
                        dt_out: 0.1,
                    },
                    &SolverSettings::default(),
                    &mut |t, _| {
                        seen.push(t);
                        if t >= 0.45 {
                            ControlFlow::Break(())
                        } else {
                            ControlFlow::Continue(())
                        }
                    },
                )
                .unwrap_err();
            assert_eq!(seen.len(), 6, "{method:?}: {seen:?}");
            assert!((seen[5] - 0.5).abs() < 1e-12, "{method:?}: {seen:?}");
            assert_eq!(
                failure.error,
                SolveError::Interrupted { t: seen[5] },
                "{method:?}"
            );
            assert!(failure.statistics.steps > 0, "{method:?}");
        }
    }

    /// A wall-time budget stops every method with the time reached, the samples before it kept.
    #[test]
    fn the_wall_time_limit_stops_every_method_and_keeps_the_samples() {
        for method in Method::ALL {
            let sys = Rc::new(Oscillator {
                omega: 50.0,
                calls: Cell::new(0),
            });
            let mut last = -1.0;
            let failure = integrator(method)
                .integrate(
                    sys,
                    &[1.0, 0.0],
                    OutputGrid {
                        t_end: 1e4,
                        dt_out: 0.1,
                    },
                    &SolverSettings {
                        method,
                        max_wall_time: Some(1e-3),
                        ..Default::default()
                    },
                    &mut |t, _| {
                        last = t;
                        ControlFlow::Continue(())
                    },
                )
                .unwrap_err();
            match failure.error {
                SolveError::WallTime { t, limit } => {
                    assert_eq!(limit, 1e-3);
                    assert!(
                        last >= 0.0 && last <= t && t < 1e4,
                        "{method:?}: {last} {t}"
                    );
                }
                other => panic!("{method:?}: {other}"),
            }
        }
    }

    /// The Prothero-Robinson problem x' = -k (x - cos t) - sin t, x = cos t: stiff for large k
    /// once the transient is gone, since the explicit step is held at h |k| < 6.1.
    struct Stiff {
        k: f64,
    }
    impl OdeSystem for Stiff {
        fn dimension(&self) -> usize {
            1
        }
        fn rhs(&self, t: f64, x: &[f64], dxdt: &mut [f64]) {
            dxdt[0] = -self.k * (x[0] - t.cos()) - t.sin();
        }
    }

    /// DOP853's stiffness test flags the stiff problem early and leaves the oscillator alone.
    #[test]
    fn dop853_detects_a_stiff_problem_and_not_an_oscillator() {
        let grid = OutputGrid {
            t_end: 1.0,
            dt_out: 0.1,
        };
        let run = |system: Rc<dyn OdeSystem>, x0: &[f64]| {
            integrator(Method::Dop853)
                .integrate(system, x0, grid, &SolverSettings::default(), &mut |_, _| {
                    ControlFlow::Continue(())
                })
                .unwrap()
        };
        let stiff = run(Rc::new(Stiff { k: 1e5 }), &[1.0]);
        let at = stiff.stiff_at.expect("flagged");
        // The transient is gone within a few 1/k; 15 steps of h ~ 6 / k follow.
        assert!(at < 1e-2, "flagged at {at}");
        let calm = run(Rc::new(Stiff { k: 1.0 }), &[1.0]);
        assert_eq!(calm.stiff_at, None);
        let oscillator = Oscillator {
            omega: 2.0 * std::f64::consts::PI * 5.0,
            calls: Cell::new(0),
        };
        assert_eq!(run(Rc::new(oscillator), &[1.0, 0.0]).stiff_at, None);
    }

    struct BlowUp;
    impl OdeSystem for BlowUp {
        fn dimension(&self) -> usize {
            1
        }
        fn rhs(&self, _t: f64, x: &[f64], dxdt: &mut [f64]) {
            dxdt[0] = x[0] * x[0];
        }
    }

    #[test]
    fn a_blow_up_reports_the_time_reached_and_keeps_earlier_samples() {
        for method in [Method::Bdf, Method::Dop853] {
            blow_up_with(method);
        }
    }

    fn blow_up_with(method: Method) {
        // x' = x^2, x(0) = 1: x = 1 / (1 - t), singular at t = 1.
        let mut last = 0.0;
        let err = integrator(method)
            .integrate(
                Rc::new(BlowUp),
                &[1.0],
                OutputGrid {
                    t_end: 2.0,
                    dt_out: 0.1,
                },
                &SolverSettings::default(),
                &mut |t, x| {
                    last = t;
                    if t < 0.95 {
                        assert!((x[0] - 1.0 / (1.0 - t)).abs() < 1e-3 / (1.0 - t).powi(2));
                    }
                    ControlFlow::Continue(())
                },
            )
            .unwrap_err();
        let t = err.error.time_reached();
        assert!((0.99..=1.01).contains(&t), "{method:?}: {err:?}");
        assert!(
            last >= 0.9 && last <= t,
            "{method:?}: last sample at {last}"
        );
        assert!(
            err.statistics.steps > 10,
            "{method:?}: steps counted: {err:?}"
        );
        assert!(err.statistics.rhs_evaluations > err.statistics.steps);
    }
}
