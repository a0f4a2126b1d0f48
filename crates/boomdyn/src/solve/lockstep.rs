//! Two integrations in lock step, so that their evaluations of the right-hand side can go to
//! one call (two states in the two lanes of one program, `dynamics::program::Pair`).
//!
//! A run is an async function that awaits every evaluation ([`Evaluate::rhs`]). Alone
//! ([`Alone`], [`alone`]) the evaluation is the system's own and the run never waits: it is
//! the plain loop it would be without async. In a pair ([`in_pair`]) each run posts its
//! evaluation to its [`Lane`] and waits; when both wait, or one waits and the other has ended,
//! the pair's evaluator ([`PairedRhs`]) computes what they posted and both go on to their next
//! evaluation. Each run keeps its own state, step sizes and decisions, and each evaluation
//! gives the bits it gives alone, so each run gives exactly its results alone, whatever it is
//! paired with.

use super::OdeSystem;
use std::cell::Cell;
use std::future::Future;
use std::pin::{pin, Pin};
use std::task::{Context, Poll, Waker};

/// Where a run sends its evaluations of x' = g(t, x): a run calls [`Evaluate::now`], and
/// awaits [`Evaluate::rhs`] where that could not evaluate.
pub(crate) trait Evaluate {
    /// `dxdt` = g(t, x) at once, if this evaluator answers without waiting (a run alone); false
    /// if not. (The run alone then never builds the future of `rhs`: measured, its frame cost
    /// 2-3 % of a DOP853 run of `hold`.)
    fn now(&self, t: f64, x: &[f64], dxdt: &mut [f64]) -> bool;
    /// `dxdt` = g(t, x), when the evaluator has it.
    async fn rhs(&self, t: f64, x: &[f64], dxdt: &mut [f64]);
}

/// A run alone: every evaluation is the system's own, at once.
pub(crate) struct Alone<'a>(pub &'a dyn OdeSystem);

impl Evaluate for Alone<'_> {
    fn now(&self, t: f64, x: &[f64], dxdt: &mut [f64]) -> bool {
        self.0.rhs(t, x, dxdt);
        true
    }

    async fn rhs(&self, t: f64, x: &[f64], dxdt: &mut [f64]) {
        self.0.rhs(t, x, dxdt);
    }
}

/// The result of a run over [`Alone`], which never waits.
pub(crate) fn alone<F: Future>(run: F) -> F::Output {
    let mut run = pin!(run);
    let mut context = Context::from_waker(Waker::noop());
    loop {
        if let Poll::Ready(v) = run.as_mut().poll(&mut context) {
            return v;
        }
    }
}

/// One run's side of a pair: the evaluation it waits for, while it waits.
#[derive(Debug, Default)]
pub(crate) struct Lane {
    request: Cell<Option<Request>>,
}

/// An evaluation waited for: t, and where x and dx/dt are in the waiting run.
#[derive(Debug, Clone, Copy)]
struct Request {
    t: f64,
    x: (*const f64, usize),
    dxdt: (*mut f64, usize),
}

impl Lane {
    fn peek(&self) -> Option<Request> {
        self.request.get()
    }

    /// Take the evaluation this lane waits for and compute it with `f(t, x, dxdt)`; false if
    /// it waits for none.
    fn answer(&self, f: impl FnOnce(f64, &[f64], &mut [f64])) -> bool {
        let Some(r) = self.request.take() else {
            return false;
        };
        // SAFETY: the pointers are those of the `x` and `dxdt` of the `rhs` call that waits
        // at its `Wait` (`Evaluate for &Lane`), borrowed for that call, which can only end
        // after the run is polled again: until then nothing else reads or writes them, and
        // x and dxdt are different buffers of the run.
        let (x, dxdt) = unsafe {
            (
                std::slice::from_raw_parts(r.x.0, r.x.1),
                std::slice::from_raw_parts_mut(r.dxdt.0, r.dxdt.1),
            )
        };
        f(r.t, x, dxdt);
        true
    }
}

impl Evaluate for &Lane {
    fn now(&self, _: f64, _: &[f64], _: &mut [f64]) -> bool {
        false
    }

    /// Waits once, with x and dx/dt where they are: [`in_pair`] computes dx/dt in place (no
    /// copies) before it polls the run again.
    async fn rhs(&self, t: f64, x: &[f64], dxdt: &mut [f64]) {
        self.request.set(Some(Request {
            t,
            x: (x.as_ptr(), x.len()),
            dxdt: (dxdt.as_mut_ptr(), dxdt.len()),
        }));
        Wait(false).await;
    }
}

/// Pending once, then ready: hands control back to [`in_pair`] once.
struct Wait(bool);

impl Future for Wait {
    type Output = ();
    fn poll(mut self: Pin<&mut Self>, _: &mut Context<'_>) -> Poll<()> {
        if self.0 {
            Poll::Ready(())
        } else {
            self.0 = true;
            Poll::Pending
        }
    }
}

/// Evaluates the right-hand sides of the two runs of a pair.
pub(crate) trait PairedRhs {
    /// `dxdt[l]` = g_l(`t[l]`, `x[l]`) for both runs l at once.
    fn rhs_pair(&self, t: [f64; 2], x: [&[f64]; 2], dxdt: [&mut [f64]; 2]);
    /// `dxdt` = g_l(t, x) of run `l` alone (the other has ended).
    fn rhs(&self, l: usize, t: f64, x: &[f64], dxdt: &mut [f64]);
}

/// The answers of [`in_pair`]: both lanes' evaluations through one `rhs_pair` call.
fn answer_both(lanes: [&Lane; 2], pair: &dyn PairedRhs) -> bool {
    let (Some(_), Some(_)) = (lanes[0].peek(), lanes[1].peek()) else {
        return false;
    };
    lanes[0].answer(|t0, x0, d0| {
        lanes[1].answer(|t1, x1, d1| pair.rhs_pair([t0, t1], [x0, x1], [d0, d1]));
    })
}

/// Run `a` and `b`, two runs whose evaluations go to `lanes[0]` and `lanes[1]`, in lock step:
/// each evaluation of one beside the next of the other, through `pair`; a run that ends first
/// leaves the other to evaluate alone.
pub(crate) fn in_pair<A: Future, B: Future>(
    a: A,
    b: B,
    lanes: [&Lane; 2],
    pair: &dyn PairedRhs,
) -> (A::Output, B::Output) {
    let (mut a, mut b) = (pin!(a), pin!(b));
    let (mut done_a, mut done_b) = (None, None);
    let mut context = Context::from_waker(Waker::noop());
    loop {
        if done_a.is_none() {
            if let Poll::Ready(v) = a.as_mut().poll(&mut context) {
                done_a = Some(v);
            }
        }
        if done_b.is_none() {
            if let Poll::Ready(v) = b.as_mut().poll(&mut context) {
                done_b = Some(v);
            }
        }
        // A run that did not end waits for an evaluation: `Wait` is the only pending future.
        if answer_both(lanes, pair)
            || lanes[0].answer(|t, x, dxdt| pair.rhs(0, t, x, dxdt))
            || lanes[1].answer(|t, x, dxdt| pair.rhs(1, t, x, dxdt))
        {
            continue;
        }
        if let (Some(a), Some(b)) = (done_a.take(), done_b.take()) {
            return (a, b);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solve::{
        dop853_pair, Dop853Integrator, Integrator, OutputGrid, SolveFailure, SolverSettings,
        SolverStatistics,
    };
    use std::ops::ControlFlow;
    use std::rc::Rc;

    /// x'' = -w^2 x (two states).
    struct Oscillator(f64);
    impl OdeSystem for Oscillator {
        fn dimension(&self) -> usize {
            2
        }
        fn rhs(&self, _t: f64, x: &[f64], dxdt: &mut [f64]) {
            dxdt[0] = x[1];
            dxdt[1] = -self.0 * self.0 * x[0];
        }
    }

    /// x' = x cos t (one state, time-dependent).
    struct Periodic;
    impl OdeSystem for Periodic {
        fn dimension(&self) -> usize {
            1
        }
        fn rhs(&self, t: f64, x: &[f64], dxdt: &mut [f64]) {
            dxdt[0] = x[0] * t.cos();
        }
    }

    /// x' = x^2, x(0) = 1: singular at t = 1.
    struct BlowUp;
    impl OdeSystem for BlowUp {
        fn dimension(&self) -> usize {
            1
        }
        fn rhs(&self, _t: f64, x: &[f64], dxdt: &mut [f64]) {
            dxdt[0] = x[0] * x[0];
        }
    }

    /// Each system's own evaluation, counting the calls of both kinds.
    struct Counting<'a> {
        systems: [&'a dyn OdeSystem; 2],
        paired: Cell<usize>,
        alone: Cell<usize>,
    }
    impl PairedRhs for Counting<'_> {
        fn rhs_pair(&self, t: [f64; 2], x: [&[f64]; 2], dxdt: [&mut [f64]; 2]) {
            self.paired.set(self.paired.get() + 1);
            let [d0, d1] = dxdt;
            self.systems[0].rhs(t[0], x[0], d0);
            self.systems[1].rhs(t[1], x[1], d1);
        }
        fn rhs(&self, l: usize, t: f64, x: &[f64], dxdt: &mut [f64]) {
            self.alone.set(self.alone.get() + 1);
            self.systems[l].rhs(t, x, dxdt);
        }
    }

    type Outcome = (Vec<(u64, Vec<u64>)>, Result<SolverStatistics, SolveFailure>);

    /// A run's samples as bits, stopping after `stop_after` samples.
    fn observe(
        samples: &mut Vec<(u64, Vec<u64>)>,
        stop_after: usize,
        t: f64,
        x: &[f64],
    ) -> ControlFlow<()> {
        samples.push((t.to_bits(), x.iter().map(|v| v.to_bits()).collect()));
        if samples.len() >= stop_after {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    }

    /// Two DOP853 runs in lock step give each exactly what it gives alone: every sample to the
    /// bit, the statistics, the failure. The pairs mix sizes and lengths, a run that blows up
    /// early beside one that goes on, and a run its observer stops; most evaluations are
    /// answered in pairs, the rest (after one run ended) alone.
    #[test]
    fn runs_in_lock_step_give_what_each_gives_alone() {
        let settings = SolverSettings {
            rtol: 1e-8,
            atol: 1e-11,
            ..Default::default()
        };
        let grid = |t_end: f64, dt_out: f64| OutputGrid { t_end, dt_out };
        let oscillator: Rc<dyn OdeSystem> = Rc::new(Oscillator(7.0));
        let (periodic, blow_up): (Rc<dyn OdeSystem>, Rc<dyn OdeSystem>) =
            (Rc::new(Periodic), Rc::new(BlowUp));
        // A run: the system, x(0), the grid, and after how many samples its observer stops.
        type Run = (Rc<dyn OdeSystem>, Vec<f64>, OutputGrid, usize);
        let cases: [[Run; 2]; 3] = [
            [
                (
                    oscillator.clone(),
                    vec![1.0, 0.0],
                    grid(3.0, 0.01),
                    usize::MAX,
                ),
                (periodic.clone(), vec![1.0], grid(10.0, 0.05), usize::MAX),
            ],
            [
                (blow_up, vec![1.0], grid(2.0, 0.1), usize::MAX),
                (
                    oscillator.clone(),
                    vec![0.0, 2.0],
                    grid(4.0, 0.003),
                    usize::MAX,
                ),
            ],
            [
                (periodic, vec![2.0], grid(5.0, 0.01), 37),
                (oscillator, vec![1.0, -1.0], grid(1.0, 0.25), usize::MAX),
            ],
        ];
        for (k, pair) in cases.iter().enumerate() {
            let alone: Vec<Outcome> = pair
                .iter()
                .map(|(system, x0, grid, stop)| {
                    let mut samples = Vec::new();
                    let r = Dop853Integrator.integrate(
                        system.clone(),
                        x0,
                        *grid,
                        &settings,
                        &mut |t, x| observe(&mut samples, *stop, t, x),
                    );
                    (samples, r)
                })
                .collect();
            let systems: [&dyn OdeSystem; 2] = [&*pair[0].0, &*pair[1].0];
            let counting = Counting {
                systems,
                paired: Cell::new(0),
                alone: Cell::new(0),
            };
            let (mut first, mut second) = (Vec::new(), Vec::new());
            let [r0, r1] = dop853_pair(
                systems,
                &counting,
                [&pair[0].1, &pair[1].1],
                [pair[0].2, pair[1].2],
                [&settings, &settings],
                [
                    &mut |t, x| observe(&mut first, pair[0].3, t, x),
                    &mut |t, x| observe(&mut second, pair[1].3, t, x),
                ],
            );
            let together = [(first, r0), (second, r1)];
            for (l, (a, t)) in alone.iter().zip(&together).enumerate() {
                assert_eq!(a.0, t.0, "pair {k}, run {l}: samples");
                assert_eq!(a.1, t.1, "pair {k}, run {l}: outcome");
            }
            let evaluations = |r: &Result<SolverStatistics, SolveFailure>| match r {
                Ok(s) => s.rhs_evaluations,
                Err(f) => f.statistics.rhs_evaluations,
            };
            let (e0, e1) = (evaluations(&together[0].1), evaluations(&together[1].1));
            assert_eq!(counting.paired.get(), e0.min(e1), "pair {k}");
            assert_eq!(counting.alone.get(), e0.max(e1) - e0.min(e1), "pair {k}");
            assert!(
                counting.paired.get() > 30,
                "pair {k}: {}",
                counting.paired.get()
            );
        }
    }
}
