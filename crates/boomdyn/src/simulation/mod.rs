//! One simulation: a compiled model, its actuation, an initial state, a solver, and the
//! sampled [`Results`].
//!
//! The state handed to the solver is x = [z, z', w] with x' = [z', z'', w']: z'' from the
//! equations of motion `Model::accelerations` (stroke constraints included) and w the states of
//! the hydraulic cylinders, one block of `hydraulics::STATES` each in the order of the
//! cylinders (`StateLayout`), read and written through `HydraulicState`, with the rates of
//! `dynamics::hydraulics` and the valve command of [`crate::control`]. Every sample
//! records the coordinates and rates, the platform position and acceleration, the cylinder
//! lengths and forces, and the references and hydraulic states of the driven cylinders.

use crate::control::Actuation;
use crate::dynamics::hydraulics::{self, HydraulicState};
use crate::dynamics::program::{self, Program, Refusal, Traced};
use crate::dynamics::{DriveInputBuffers, DynamicsError, Scalar, Workspace};
use crate::model::{Drive, Model};
use crate::solve::{
    all_finite, dop853_pair, integrator, Method, OdeSystem, OutputGrid, PairedRhs, SolveError,
    SolverSettings, SolverStatistics,
};
use num_dual::Dual64;
use std::cell::{Cell, OnceCell, RefCell};
use std::ops::{ControlFlow, Range};
use std::rc::Rc;
use std::time::Instant;

mod pose;
mod results;
pub use pose::{ArmPose, PoseDrawer};
pub use results::{
    BoomResults, BoomSample, Column, CylinderResults, CylinderSample, HydraulicResults,
    HydraulicSample, ModeResults, PlatformResults, PlatformSample, Results, Sample,
};

/// Why a simulation could not start.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimulationError {
    /// The initial state does not have the model's layout.
    #[error("the initial state has {found} entries: expected {expected} (z, z' and {drive_states} drive states)")]
    InitialState {
        /// Entries given.
        found: usize,
        /// Entries of the layout.
        expected: usize,
        /// Of which drive states.
        drive_states: usize,
    },
    /// The actuation was made for another model.
    #[error("the actuation has {found} cylinder references: the model has {expected} cylinders")]
    Actuation {
        /// References given.
        found: usize,
        /// Cylinders of the model.
        expected: usize,
    },
}

/// Where the parts of the state x = [z, z', w] sit: the coordinates and the block of solver
/// states of each hydraulic cylinder.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct StateLayout {
    coordinates: usize,
    hydraulic: Vec<Option<usize>>,
    dimension: usize,
}

impl StateLayout {
    /// The layout of `model`: z and z', then one block per hydraulic cylinder.
    pub fn new(model: &Model) -> StateLayout {
        let coordinates = model.coordinates();
        let mut next = 2 * coordinates;
        let hydraulic = model
            .cylinders
            .iter()
            .map(|c| match c.drive {
                Drive::Hydraulic(_) => {
                    next += hydraulics::STATES;
                    Some(next - hydraulics::STATES)
                }
                _ => None,
            })
            .collect();
        StateLayout {
            coordinates,
            hydraulic,
            dimension: next,
        }
    }

    /// Number of generalized coordinates n (z has n entries).
    pub fn coordinates(&self) -> usize {
        self.coordinates
    }

    /// Length of x.
    pub fn dimension(&self) -> usize {
        self.dimension
    }

    /// Number of drive states (after z and z').
    pub fn drive_states(&self) -> usize {
        self.dimension - 2 * self.coordinates
    }

    /// Whether `x` has this layout's length.
    pub fn check(&self, x: &[f64]) -> Result<(), SimulationError> {
        if x.len() == self.dimension {
            Ok(())
        } else {
            Err(SimulationError::InitialState {
                found: x.len(),
                expected: self.dimension,
                drive_states: self.drive_states(),
            })
        }
    }

    /// The block of cylinder `j`'s hydraulic states in x, if it has a hydraulic drive.
    pub fn hydraulic(&self, j: usize) -> Option<Range<usize>> {
        self.hydraulic[j].map(|o| o..o + hydraulics::STATES)
    }

    /// x = [z, z', w] with every hydraulic cylinder's block set from `states` (None for other
    /// drives, which have no states).
    pub fn state_vector(
        &self,
        z: &[f64],
        zdot: &[f64],
        states: &[Option<HydraulicState>],
    ) -> Vec<f64> {
        let mut x = z.to_vec();
        x.extend_from_slice(zdot);
        x.resize(self.dimension, 0.0);
        for (j, s) in states.iter().enumerate() {
            if let (Some(block), Some(s)) = (self.hydraulic(j), s) {
                s.write(&mut x[block]);
            }
        }
        x
    }
}

/// The scratch of one evaluation of the right-hand side over the number type `T`: the
/// workspace of the equations and the inputs the drives feed them, allocated once.
#[derive(Debug, Clone)]
pub(crate) struct Scratch<T: Scalar = f64> {
    /// The equations' workspace; after [`ArmSystem::derivative`] its `cylinders` hold the
    /// cylinder states and forces of that instant.
    pub workspace: Workspace<T>,
    inputs: DriveInputBuffers<T>,
}

impl<T: Scalar> Scratch<T> {
    fn new(model: &Model) -> Self {
        Scratch {
            workspace: Workspace::for_scalar(model),
            inputs: DriveInputBuffers::unloaded(model),
        }
    }
}

/// Evaluations of the generic right-hand side (samples included) before a system traces its
/// program: a few steps in, so that the traced state is one the integration reached (the
/// trace perturbs it away from exact zeros, which would become guards). A trace costs about
/// 0.04 ms on the seed arm and the program saves roughly 0.13 us per evaluation (0.12 against
/// 0.25 us), so it pays for itself within a few hundred more; if this process has compiled
/// the machine code of the program's structure before (the cases of a sweep after the first),
/// the program runs from here on. Otherwise the machine code (about 2.5 ms on the seed arm) is
/// compiled on a thread of its own while the generic code goes on, and the program runs from
/// the first evaluation after it is ready: the program gives the generic code's bits, so when
/// it starts changes the wall time only, never a result. (Tracing at the 50th instead of the
/// 5 000th evaluation made every preset's run as fast or faster, docs/solver.md, eighth
/// round.)
pub(crate) const PROGRAM_TRACE_AT: u32 = 50;

/// A program being compiled off the solver's thread: set once, when it is ready.
type Pending = program::Pending<Program>;

/// The equations of motion with their drives as a first-order system for the solver.
pub(crate) struct ArmSystem {
    model: Model,
    actuation: Actuation,
    layout: StateLayout,
    scratch: RefCell<Scratch>,
    tangent: RefCell<TangentScratch>,
    failure: Cell<Option<DynamicsError>>,
    /// The specialized program of the accelerations (`dynamics::program`), traced at the
    /// [`PROGRAM_TRACE_AT`]-th evaluation and used from then on, or from when its machine code
    /// is compiled; `None` inside when the model has none. Not traced at all when programs are
    /// switched off.
    program: OnceCell<Option<Program>>,
    /// A trace whose machine code is being compiled on another thread.
    pending: RefCell<Option<Pending>>,
    specialized: bool,
    /// Evaluations (and samples) so far, up to [`PROGRAM_TRACE_AT`].
    evaluations: Cell<u32>,
    /// The program's registers.
    registers: RefCell<Vec<f64>>,
}

/// Dual-number scratch of [`OdeSystem::jacobian_vector_product`]: x + eps v, g(x + eps v) and
/// the scratch of the equations, allocated once with the system.
struct TangentScratch {
    scratch: Scratch<Dual64>,
    x: Vec<Dual64>,
    dxdt: Vec<Dual64>,
}

impl ArmSystem {
    /// Wrap a model and its actuation (one reference per cylinder).
    pub fn driven(model: Model, actuation: Actuation) -> Result<ArmSystem, SimulationError> {
        if actuation.references.len() != model.cylinders.len() {
            return Err(SimulationError::Actuation {
                found: actuation.references.len(),
                expected: model.cylinders.len(),
            });
        }
        let layout = StateLayout::new(&model);
        let n = layout.dimension();
        let tangent = RefCell::new(TangentScratch {
            scratch: Scratch::new(&model),
            x: vec![Dual64::from_re(0.0); n],
            dxdt: vec![Dual64::from_re(0.0); n],
        });
        Ok(ArmSystem {
            scratch: RefCell::new(Scratch::new(&model)),
            model,
            actuation,
            layout,
            tangent,
            failure: Cell::new(None),
            program: OnceCell::new(),
            pending: RefCell::new(None),
            specialized: program::enabled(),
            evaluations: Cell::new(0),
            registers: RefCell::new(Vec::new()),
        })
    }

    /// The layout of the state vector.
    pub fn layout(&self) -> &StateLayout {
        &self.layout
    }

    /// The compiled model.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// The actuation, whose [`Actuation::external`] a master may change between steps.
    pub fn actuation(&self) -> &Actuation {
        &self.actuation
    }

    /// `settings` with [`crate::solve::Method::Auto`] resolved for this model by the smallest
    /// structural damping ratio of its booms with modes.
    pub fn resolved(&self, settings: &SolverSettings) -> SolverSettings {
        let min_damping = self
            .model
            .booms
            .iter()
            .zip(&self.model.arm.booms)
            .filter(|(b, _)| b.modes > 0)
            .map(|(_, a)| a.damping_ratio)
            .reduce(f64::min);
        let mut settings = *settings;
        settings.method = settings.method.resolve(min_damping);
        settings
    }

    /// The Jacobian dg/dx at (t, x), column by column from the exact products J e_i of
    /// [`OdeSystem::jacobian_vector_product`]; `None` if an evaluation fails (the reason is in
    /// [`OdeSystem::failure`]).
    pub fn jacobian(&self, t: f64, x: &[f64]) -> Option<nalgebra::DMatrix<f64>> {
        let n = self.dimension();
        let mut jacobian = nalgebra::DMatrix::zeros(n, n);
        let (mut unit, mut column) = (vec![0.0; n], vec![0.0; n]);
        for i in 0..n {
            unit[i] = 1.0;
            self.jacobian_vector_product(t, x, &unit, &mut column);
            unit[i] = 0.0;
            if column.iter().any(|c| !c.is_finite()) {
                return None;
            }
            jacobian.column_mut(i).copy_from_slice(&column);
        }
        Some(jacobian)
    }

    /// Scratch space for [`ArmSystem::derivative`] over f64.
    pub fn scratch(&self) -> Scratch {
        Scratch::new(&self.model)
    }

    /// x' = g(t, x) into `dxdt`, using `scratch`; afterwards `scratch.workspace.cylinders`
    /// holds the cylinder states and forces of this instant. Over dual numbers x + eps v it
    /// gives g + eps J v.
    pub fn derivative<T: Scalar>(
        &self,
        t: f64,
        x: &[T],
        scratch: &mut Scratch<T>,
        dxdt: &mut [T],
    ) -> Result<(), DynamicsError> {
        let nz = self.layout.coordinates();
        let (z, zdot) = (&x[..nz], &x[nz..2 * nz]);
        self.drive_inputs(t, x, &mut scratch.inputs);
        let dzdot = &mut dxdt[nz..2 * nz];
        self.model.accelerations(
            z,
            zdot,
            scratch.inputs.inputs(),
            &mut scratch.workspace,
            dzdot,
        )?;
        self.drive_rates(t, x, &scratch.workspace.cylinders, dxdt);
        Ok(())
    }

    /// What the drives feed the equations at (t, x): chamber pressures, stroke references,
    /// force offsets.
    fn drive_inputs<T: Scalar>(&self, t: f64, x: &[T], inputs: &mut DriveInputBuffers<T>) {
        let act = &self.actuation;
        for (j, c) in self.model.cylinders.iter().enumerate() {
            match (&c.drive, self.layout.hydraulic(j)) {
                (Drive::Hydraulic(_), Some(block)) => {
                    inputs.chamber_pressures[j] = HydraulicState::read(&x[block]).pressures;
                }
                (Drive::Stroke {}, _) => {
                    inputs.stroke_references[j] = act.stroke_reference(j, t);
                }
                (Drive::Passive {}, _) => {
                    inputs.force_offsets[j] = act.external.force_offset(j);
                }
                _ => {}
            }
        }
    }

    /// dx/dt but z'' from the cylinder states after the accelerations: z' and the rates of the
    /// drive states.
    fn drive_rates<T: Scalar>(
        &self,
        t: f64,
        x: &[T],
        cylinders: &[crate::dynamics::CylinderState<T>],
        dxdt: &mut [T],
    ) {
        let nz = self.layout.coordinates();
        let (z, zdot) = (&x[..nz], &x[nz..2 * nz]);
        dxdt[..nz].copy_from_slice(zdot);
        let act = &self.actuation;
        for (j, c) in self.model.cylinders.iter().enumerate() {
            let (Drive::Hydraulic(h), Some(block)) = (&c.drive, self.layout.hydraulic(j)) else {
                continue;
            };
            let state = HydraulicState::read(&x[block.clone()]);
            let s = &cylinders[j];
            let signal = act.damping_signal(j, h, state.pressures, z);
            let highpassed = signal - state.filtered_signal;
            let command = act.valve_command(j, h, t, s.length, state.pressures, highpassed);
            // The high pass T_hp s_f' = s - s_f; nothing to filter without active damping.
            let filter_rate = match &act.active_damping {
                Some(a) => highpassed / a.highpass_time,
                None => T::zero(),
            };
            state.write_rates(h, s.length, s.rate, command, filter_rate, &mut dxdt[block]);
        }
    }

    /// The model's program: traced at a slight perturbation of `x` (away from exact zeros of
    /// computed values, which would become guards) at the [`PROGRAM_TRACE_AT`]-th call, used
    /// from then on if its machine code was compiled before in the process, else from the first
    /// call after [`compile_aside`] has compiled it; `None` before, if programs are off or if
    /// the model has none.
    fn program(&self, t: f64, x: &[f64]) -> Option<&Program> {
        if !self.specialized {
            return None;
        }
        if let Some(program) = self.program.get() {
            return program.as_ref();
        }
        let ready = |program: Result<Program, Refusal>| {
            let program = program.ok();
            if let Some(p) = &program {
                *self.registers.borrow_mut() = p.registers();
            }
            // Only this function sets the cell, after the test above.
            self.program.get_or_init(|| program).as_ref()
        };
        let compiled = self
            .pending
            .borrow()
            .as_ref()
            .map(|pending| pending.get().cloned());
        match compiled {
            Some(Some(program)) => return ready(program),
            Some(None) => return None,
            None => {}
        }
        let n = self.evaluations.get().saturating_add(1);
        self.evaluations.set(n);
        if n != PROGRAM_TRACE_AT {
            return None;
        }
        let nz = self.layout.coordinates();
        let traced = perturbed(x);
        let mut inputs = DriveInputBuffers::unloaded(&self.model);
        self.drive_inputs(t, &traced, &mut inputs);
        match Program::trace_compiled(
            &self.model,
            &traced[..nz],
            &traced[nz..2 * nz],
            inputs.inputs(),
        ) {
            Ok(Ok(program)) => ready(Ok(program)),
            Ok(Err(traced)) => {
                *self.pending.borrow_mut() = Some(compile_aside(traced, &self.model));
                None
            }
            Err(refusal) => ready(Err(refusal)),
        }
    }

    /// Whether the program runs (`Some(true)`), is being compiled aside (`Some(false)`), or
    /// neither (`None`: not traced yet, refused, or switched off).
    #[cfg(test)]
    pub(crate) fn program_ready(&self) -> Option<bool> {
        match (self.program.get(), self.pending.borrow().as_ref()) {
            (Some(p), _) => p.is_some().then_some(true),
            (None, Some(_)) => Some(false),
            (None, None) => None,
        }
    }

    /// dx/dt through the program, if the model has one and its guards hold at (t, x).
    fn specialized_derivative(
        &self,
        t: f64,
        x: &[f64],
        scratch: &mut Scratch,
        dxdt: &mut [f64],
    ) -> bool {
        let Some(program) = self.program(t, x) else {
            return false;
        };
        let nz = self.layout.coordinates();
        self.drive_inputs(t, x, &mut scratch.inputs);
        let mut registers = self.registers.borrow_mut();
        let cylinders = &mut scratch.workspace.cylinders;
        if !program.accelerations(
            &x[..nz],
            &x[nz..2 * nz],
            scratch.inputs.inputs(),
            &mut registers,
            &mut dxdt[nz..2 * nz],
            cylinders,
        ) {
            return false;
        }
        self.drive_rates(t, x, cylinders, dxdt);
        true
    }
}

/// Two systems evaluated side by side ([`simulate_driven_pair`]): where both have their
/// programs and the two share one structure, one call of the pair's two-lane machine code
/// (`program::Pair`, compiled aside the first time) evaluates both states; every other
/// evaluation (before the programs, when a guard differs in either lane, non-finite states) is
/// each system's own. Each lane gives its own program's bits, which are the generic code's, so
/// each system's evaluations are what they are alone.
struct ArmPair<'s> {
    systems: [&'s ArmSystem; 2],
    state: RefCell<PairState>,
}

/// Where the pair's machine code stands.
enum PairState {
    /// Not both programs yet.
    Waiting,
    /// Being compiled aside.
    Compiling(program::Pending<()>),
    Ready(program::Pair),
    /// The programs differ in structure, or the pair has no machine code: every evaluation
    /// apart.
    Apart,
}

impl<'s> ArmPair<'s> {
    fn new(systems: [&'s ArmSystem; 2]) -> ArmPair<'s> {
        ArmPair {
            systems,
            state: RefCell::new(PairState::Waiting),
        }
    }

    /// Both evaluations in one call of the pair's machine code, if it can: false leaves
    /// `dxdt` undefined.
    fn together(&self, t: [f64; 2], x: [&[f64]; 2], dxdt: [&mut [f64]; 2]) -> bool {
        if !x.iter().all(|x| all_finite(x)) {
            return false;
        }
        let [a, b] = self.systems;
        let (Some(Some(pa)), Some(Some(pb))) = (a.program.get(), b.program.get()) else {
            return false;
        };
        let mut state = self.state.borrow_mut();
        let next = match &*state {
            PairState::Waiting if !pa.pairs_with(pb) => Some(PairState::Apart),
            PairState::Waiting => Some(match program::Pair::new(pa, pb) {
                Some(pair) => PairState::Ready(pair),
                None => PairState::Compiling(program::Pair::compile(pa)),
            }),
            PairState::Compiling(pending) => match pending.get() {
                Some(Ok(())) => {
                    Some(program::Pair::new(pa, pb).map_or(PairState::Apart, PairState::Ready))
                }
                Some(Err(_)) => Some(PairState::Apart),
                None => None,
            },
            PairState::Ready(_) | PairState::Apart => None,
        };
        if let Some(next) = next {
            *state = next;
        }
        let PairState::Ready(pair) = &mut *state else {
            return false;
        };
        let nz = a.layout.coordinates();
        let (mut sa, mut sb) = (a.scratch.borrow_mut(), b.scratch.borrow_mut());
        let (sa, sb) = (&mut *sa, &mut *sb);
        a.drive_inputs(t[0], x[0], &mut sa.inputs);
        b.drive_inputs(t[1], x[1], &mut sb.inputs);
        let [da, db] = dxdt;
        let states = [
            (&x[0][..2 * nz], sa.inputs.inputs()),
            (&x[1][..2 * nz], sb.inputs.inputs()),
        ];
        if !pair.accelerations(
            states,
            [&mut da[nz..2 * nz], &mut db[nz..2 * nz]],
            [&mut sa.workspace.cylinders, &mut sb.workspace.cylinders],
        ) {
            return false;
        }
        a.drive_rates(t[0], x[0], &sa.workspace.cylinders, da);
        b.drive_rates(t[1], x[1], &sb.workspace.cylinders, db);
        a.failure.set(None);
        b.failure.set(None);
        #[cfg(test)]
        PAIRED_EVALUATIONS.with(|n| n.set(n.get() + 1));
        true
    }
}

#[cfg(test)]
thread_local! {
    /// Evaluations of two states in one call of a pair's machine code on this thread (tests).
    pub(crate) static PAIRED_EVALUATIONS: Cell<usize> = const { Cell::new(0) };
}

impl PairedRhs for ArmPair<'_> {
    fn rhs_pair(&self, t: [f64; 2], x: [&[f64]; 2], dxdt: [&mut [f64]; 2]) {
        let [da, db] = dxdt;
        if !self.together(t, x, [&mut *da, &mut *db]) {
            self.systems[0].rhs(t[0], x[0], da);
            self.systems[1].rhs(t[1], x[1], db);
        }
    }

    fn rhs(&self, l: usize, t: f64, x: &[f64], dxdt: &mut [f64]) {
        self.systems[l].rhs(t, x, dxdt);
    }
}

/// `x` moved slightly (by 0.5e-7 to 1e-7 relative, differently in each entry), away from the
/// exact zeros of computed values that would become guards of a program traced there.
fn perturbed(x: &[f64]) -> Vec<f64> {
    x.iter()
        .enumerate()
        .map(|(i, &v)| v + 1e-7 * (1.0 + v.abs()) * (0.5 + 0.5 * ((i * 7919 % 97) as f64 / 97.0)))
        .collect()
}

/// Compile the machine code of `traced` aside ([`program::aside`]), with a copy of the model
/// for the check at the traced state.
fn compile_aside(traced: Traced, model: &Model) -> Pending {
    let copy = model.clone();
    program::aside(move || traced.compile(&copy))
}

impl OdeSystem for ArmSystem {
    fn dimension(&self) -> usize {
        self.layout.dimension()
    }

    fn rhs(&self, t: f64, x: &[f64], dxdt: &mut [f64]) {
        if !all_finite(x) {
            dxdt.fill(f64::NAN);
            return;
        }
        let mut scratch = self.scratch.borrow_mut();
        if self.specialized_derivative(t, x, &mut scratch, dxdt) {
            self.failure.set(None);
            return;
        }
        match self.derivative(t, x, &mut scratch, dxdt) {
            Ok(()) => self.failure.set(None),
            Err(e) => {
                self.failure.set(Some(e));
                dxdt.fill(f64::NAN);
            }
        }
    }

    /// One evaluation of g on the dual numbers x + eps v: its dual part is J v, exact to
    /// rounding. A failed evaluation, a non-finite x or v, or a non-finite product fills `jv`
    /// with NaN and records why for [`OdeSystem::failure`].
    fn jacobian_vector_product(&self, t: f64, x: &[f64], v: &[f64], jv: &mut [f64]) -> bool {
        if x.iter().chain(v).any(|v| !v.is_finite()) {
            self.failure.set(Some(DynamicsError::NonFinite));
            jv.fill(f64::NAN);
            return true;
        }
        let mut scratch = self.tangent.borrow_mut();
        let s = &mut *scratch;
        for ((d, &xi), &vi) in s.x.iter_mut().zip(x).zip(v) {
            *d = Dual64::new(xi, vi);
        }
        match self.derivative(t, &s.x, &mut s.scratch, &mut s.dxdt) {
            Ok(()) => {
                for (j, d) in jv.iter_mut().zip(&s.dxdt) {
                    *j = d.eps;
                }
                if jv.iter().all(|j| j.is_finite()) {
                    self.failure.set(None);
                } else {
                    self.failure.set(Some(DynamicsError::NonFinite));
                    jv.fill(f64::NAN);
                }
            }
            Err(e) => {
                self.failure.set(Some(e));
                jv.fill(f64::NAN);
            }
        }
        true
    }

    fn failure(&self) -> Option<DynamicsError> {
        self.failure.get()
    }
}

/// Forms the [`Sample`] of a state: the coordinates and rates, the platform position and
/// acceleration (from z'' of one evaluation of the system), the cylinder lengths, rates and
/// forces, the references of the driven cylinders and the hydraulic states.
///
/// The evaluation and the platform's kinematics run as one program of their own when the
/// model has one ([`Program::trace_compiled_for_samples`]: traced at the first finite sample
/// after the system's own program is settled, compiled aside unless this process has its
/// machine code already, and only for a run of [`SAMPLE_PROGRAM_COMPILE_AT`] samples or
/// more), with the generic code's bits; before it is ready, where a guard differs and for a
/// non-finite state, the system's own evaluation and the generic kinematics.
pub(crate) struct Sampler {
    system: Rc<ArmSystem>,
    scratch: Scratch,
    dx: Vec<f64>,
    sample: Sample,
    program: SampleProgram,
    /// Whether to compile the samples' program if the process has no machine code of it yet.
    compile: bool,
}

/// The fewest samples for which a run compiles its samples' program (about 3 ms on another
/// core; each sample saves about 0.15 us): a run with fewer uses it only if its machine code
/// is there already, so that short runs do not compete with a busy machine for a compile
/// that does not pay. A sweep case of the preset's 0.5 ms samples over 5 s has 10 001.
pub(crate) const SAMPLE_PROGRAM_COMPILE_AT: usize = 10_000;

/// Where the sampler's program stands.
enum SampleProgram {
    /// Not traced yet.
    Untraced,
    Compiling(Pending),
    /// Running, with its registers.
    Ready(Program, Vec<f64>),
    /// None: programs are off, or the model has none.
    Generic,
}

#[cfg(test)]
thread_local! {
    /// Samples formed through a sampler's program on this thread (tests).
    pub(crate) static PROGRAM_SAMPLES: Cell<usize> = const { Cell::new(0) };
}

impl Sampler {
    /// A sampler of `system`'s states, for a run of `samples` samples.
    pub fn new(system: Rc<ArmSystem>, samples: usize) -> Sampler {
        Sampler {
            compile: samples >= SAMPLE_PROGRAM_COMPILE_AT,
            scratch: system.scratch(),
            dx: vec![0.0; system.dimension()],
            sample: Sample::for_model(&system.model),
            program: if system.specialized {
                SampleProgram::Untraced
            } else {
                SampleProgram::Generic
            },
            system,
        }
    }

    /// z'' (into `dx`) and the cylinders' lengths, rates and forces (into the scratch) at the
    /// finite state (t, x) through the sampler's program, with the platform's position and
    /// acceleration; None where it does not run.
    fn through_program(&mut self, t: f64, x: &[f64]) -> Option<([f64; 2], [f64; 2])> {
        let system = &*self.system;
        let nz = system.layout.coordinates();
        if let SampleProgram::Untraced = self.program {
            // Once the system's own program is settled (running or refused), so that its
            // compile and this one never run beside the solver at once.
            system.program.get()?;
            let traced = perturbed(x);
            let mut inputs = DriveInputBuffers::unloaded(&system.model);
            system.drive_inputs(t, &traced, &mut inputs);
            let (z, zdot) = (&traced[..nz], &traced[nz..2 * nz]);
            self.program = match Program::trace_compiled_for_samples(
                &system.model,
                z,
                zdot,
                inputs.inputs(),
            ) {
                Ok(Ok(program)) => {
                    let registers = program.registers();
                    SampleProgram::Ready(program, registers)
                }
                Ok(Err(traced)) if self.compile => {
                    SampleProgram::Compiling(compile_aside(traced, &system.model))
                }
                Ok(Err(_)) | Err(_) => SampleProgram::Generic,
            };
        }
        if let SampleProgram::Compiling(pending) = &self.program {
            self.program = match pending.get()? {
                Ok(program) => SampleProgram::Ready(program.clone(), program.registers()),
                Err(_) => SampleProgram::Generic,
            };
        }
        let SampleProgram::Ready(program, registers) = &mut self.program else {
            return None;
        };
        system.drive_inputs(t, x, &mut self.scratch.inputs);
        if !program.accelerations(
            &x[..nz],
            &x[nz..2 * nz],
            self.scratch.inputs.inputs(),
            registers,
            &mut self.dx[nz..2 * nz],
            &mut self.scratch.workspace.cylinders,
        ) {
            return None;
        }
        #[cfg(test)]
        PROGRAM_SAMPLES.with(|n| n.set(n.get() + 1));
        program.platform(registers)
    }

    /// The sample of state `x` at time `t` (s).
    pub fn sample(&mut self, t: f64, x: &[f64]) -> &Sample {
        // The programs give the generic code's bits for z'' and the cylinders' lengths, rates
        // and forces, all that is read of the evaluation here, and for the platform.
        let programmed = if all_finite(x) {
            self.through_program(t, x)
        } else {
            None
        };
        let (model, system) = (&self.system.model, &*self.system);
        let nz = model.coordinates();
        let z = &x[..nz];
        let r = &mut self.sample;
        r.time = t;
        let ok = programmed.is_some()
            || system.specialized_derivative(t, x, &mut self.scratch, &mut self.dx)
            || system
                .derivative(t, x, &mut self.scratch, &mut self.dx)
                .is_ok();
        let zddot = |i: usize| if ok { self.dx[nz + i] } else { f64::NAN };
        for (b, boom) in model.booms.iter().zip(&mut r.booms) {
            boom.angle = x[b.theta_index];
            boom.angular_velocity = x[nz + b.theta_index];
            boom.angular_acceleration = zddot(b.theta_index);
            for p in 0..b.modes {
                boom.q[p] = x[b.mode_offset + p];
                boom.dq[p] = x[nz + b.mode_offset + p];
                boom.ddq[p] = zddot(b.mode_offset + p);
            }
        }
        let ws = &mut self.scratch.workspace;
        let (p, a) = match programmed {
            Some(platform) => platform,
            None if ok => model.platform_position_and_acceleration(
                z,
                &x[nz..2 * nz],
                &self.dx[nz..2 * nz],
                ws,
            ),
            None => (model.platform_position(z, ws), [f64::NAN; 2]),
        };
        r.platform = PlatformSample {
            x: p[0],
            y: p[1],
            ax: a[0],
            ay: a[1],
        };
        let act = &system.actuation;
        for (j, (s, c)) in ws.cylinders.iter().zip(&mut r.cylinders).enumerate() {
            c.length = s.length;
            c.velocity = s.rate;
            c.force = if ok { s.force } else { f64::NAN };
            if let Some(reference) = &mut c.reference {
                *reference = act.stroke_reference(j, t)[0];
            }
            if let (Some(h), Some(block)) = (&mut c.hydraulic, system.layout.hydraulic(j)) {
                let state = HydraulicState::read(&x[block]);
                // The spool the flows see: without a spool lag, the command itself.
                let spool = match &model.cylinders[j].drive {
                    Drive::Hydraulic(d) if d.valve_time_constant == 0.0 => {
                        let signal = act.damping_signal(j, d, state.pressures, z);
                        let highpassed = signal - state.filtered_signal;
                        act.valve_command(j, d, t, s.length, state.pressures, highpassed)
                    }
                    _ => state.spool,
                };
                *h = HydraulicSample {
                    piston_pressure: state.pressures[0],
                    rod_pressure: state.pressures[1],
                    spool,
                };
            }
        }
        &self.sample
    }
}

/// A progress callback that never stops the run.
pub(crate) fn unobserved(_t: f64) -> ControlFlow<()> {
    ControlFlow::Continue(())
}

/// The outcome of one run: samples up to the end or up to the failure.
#[derive(Debug, Clone)]
pub struct RunResult {
    /// The samples, channel by channel.
    pub results: Results,
    /// Work done by the solver.
    pub statistics: SolverStatistics,
    /// Wall time of the integration (s).
    pub wall_time: f64,
    /// Name of the method used.
    pub method: &'static str,
    /// Why the run stopped early, if it did.
    pub failure: Option<SolveError>,
}

/// Integrate `model` from x(0) = `x0` = [z(0), z'(0)] over `grid` with `settings`, every
/// cylinder holding its length at z(0) (so the model may have no hydraulic drives).
///
/// `progress(t)` is called with each sample time; `ControlFlow::Break` stops the run there
/// ([`SolveError::Interrupted`]). The result holds every sample taken, also when the solver
/// fails.
#[cfg(test)]
pub(crate) fn simulate(
    model: &Model,
    x0: &[f64],
    grid: OutputGrid,
    settings: &SolverSettings,
    progress: &mut dyn FnMut(f64) -> ControlFlow<()>,
) -> Result<RunResult, SimulationError> {
    let layout = StateLayout::new(model);
    layout.check(x0)?;
    let actuation = Actuation::holding(model, &x0[..layout.coordinates()]);
    simulate_driven(model, actuation, x0, grid, settings, progress)
}

/// One run of [`simulate_driven_pair`]: the model, its actuation, x(0), the grid and the
/// solver settings.
pub(crate) type RunSetUp<'a> = (
    &'a Model,
    Actuation,
    &'a [f64],
    OutputGrid,
    &'a SolverSettings,
);

/// The two runs of [`simulate_driven`] `runs`, in lock step where both integrate with DOP853
/// without a wall-time limit (`solve::dop853_pair`: each evaluation of one beside the next of
/// the other, in the two lanes of one program once both have theirs, [`ArmPair`]), else one
/// after the other. Each result is exactly the one the run gives alone, whatever it is paired
/// with; in lock step, each run's wall time is that of the pair.
pub(crate) fn simulate_driven_pair(
    runs: [RunSetUp<'_>; 2],
) -> [Result<RunResult, SimulationError>; 2] {
    let apart = |runs: [RunSetUp<'_>; 2]| {
        runs.map(|(model, actuation, x0, grid, settings)| {
            simulate_driven(model, actuation, x0, grid, settings, &mut unobserved)
        })
    };
    let system = |(model, actuation, x0, ..): &RunSetUp<'_>| {
        let system = Rc::new(ArmSystem::driven((*model).clone(), actuation.clone())?);
        system.layout().check(x0)?;
        Ok::<_, SimulationError>(system)
    };
    let (Ok(sa), Ok(sb)) = (system(&runs[0]), system(&runs[1])) else {
        return apart(runs);
    };
    // A wall-time limit would count the other run's evaluations too: such runs go alone.
    let (settings_a, settings_b) = (sa.resolved(runs[0].4), sb.resolved(runs[1].4));
    let pairable = |s: &SolverSettings| s.method == Method::Dop853 && s.max_wall_time.is_none();
    if !pairable(&settings_a) || !pairable(&settings_b) {
        return apart(runs);
    }
    let [(model_a, _, x0_a, grid_a, _), (model_b, _, x0_b, grid_b, _)] = runs;
    let mut results_a = Results::for_model(model_a, grid_a.len().min(1 << 20));
    let mut results_b = Results::for_model(model_b, grid_b.len().min(1 << 20));
    let (mut sampler_a, mut sampler_b) = (
        Sampler::new(sa.clone(), grid_a.len()),
        Sampler::new(sb.clone(), grid_b.len()),
    );
    let pair = ArmPair::new([&sa, &sb]);
    let start = Instant::now();
    let [outcome_a, outcome_b] = dop853_pair(
        [&*sa, &*sb],
        &pair,
        [x0_a, x0_b],
        [grid_a, grid_b],
        [&settings_a, &settings_b],
        [
            &mut |t, x| {
                results_a.push(sampler_a.sample(t, x));
                ControlFlow::Continue(())
            },
            &mut |t, x| {
                results_b.push(sampler_b.sample(t, x));
                ControlFlow::Continue(())
            },
        ],
    );
    let wall_time = start.elapsed().as_secs_f64();
    let method = integrator(Method::Dop853).name();
    [
        Ok(RunResult::new(outcome_a, results_a, wall_time, method)),
        Ok(RunResult::new(outcome_b, results_b, wall_time, method)),
    ]
}

/// Integrate `model` driven by `actuation` from x(0) = `x0` = [z(0), z'(0), w(0)] over `grid`.
///
/// `progress(t)` is called with each sample time; `ControlFlow::Break` stops the run there
/// ([`SolveError::Interrupted`]). The result holds every sample taken, also when the solver
/// fails.
pub(crate) fn simulate_driven(
    model: &Model,
    actuation: Actuation,
    x0: &[f64],
    grid: OutputGrid,
    settings: &SolverSettings,
    progress: &mut dyn FnMut(f64) -> ControlFlow<()>,
) -> Result<RunResult, SimulationError> {
    let system = Rc::new(ArmSystem::driven(model.clone(), actuation)?);
    system.layout().check(x0)?;
    // Every channel holds grid.len() samples at the end: reserved once rather than grown by
    // copies (up to 2^20 samples, 8 MiB a channel; beyond that they grow as they fill).
    let mut results = Results::for_model(model, grid.len().min(1 << 20));
    let mut sampler = Sampler::new(system.clone(), grid.len());
    let settings = &system.resolved(settings);
    let method = integrator(settings.method);
    let start = Instant::now();
    let outcome = method.integrate(system, x0, grid, settings, &mut |t, x| {
        results.push(sampler.sample(t, x));
        progress(t)
    });
    let wall_time = start.elapsed().as_secs_f64();
    Ok(RunResult::new(outcome, results, wall_time, method.name()))
}

impl RunResult {
    /// The result of an integration that ended with `outcome`, with its samples `results`.
    fn new(
        outcome: Result<SolverStatistics, crate::solve::SolveFailure>,
        results: Results,
        wall_time: f64,
        method: &'static str,
    ) -> RunResult {
        let (statistics, failure) = match outcome {
            Ok(s) => (s, None),
            Err(f) => (f.statistics, Some(f.error)),
        };
        RunResult {
            results,
            statistics,
            wall_time,
            method,
            failure,
        }
    }
}
