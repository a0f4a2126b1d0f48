//! The specialized evaluation of z'' for one compiled model: a straight-line program derived
//! from the generic equations by tracing them, not a second copy of them.
//!
//! [`Program::trace_compiled`] evaluates [`Model::accelerations`] once over the recording
//! number type of [`record`], at a given state. The tape holds the assembly of M and f, the
//! cylinder kinematics and forces, the factor and the solves at the model's size, with the
//! model's data folded in as constants, constant subexpressions computed once, common
//! subexpressions shared and (here) the dead code removed. What it computes is what the
//! generic code computes, to the bit: the same f64 operations on the same operands in the same
//! order. Every later change of the generic equations reaches the program by the next trace.
//!
//! The outputs are z'' and the length, rate and force of every cylinder (what the drive
//! states and the valve commands read after the accelerations, and the samples' forces). The
//! decisions the generic code takes on values are *guards* of the program ([`record`] says
//! which): the program is the generic code only where every guard comes out as at the trace,
//! so [`Program::accelerations`] reports a differing guard and the caller evaluates that state
//! with the generic code, which also gives its errors (an indefinite mass matrix, a non-finite
//! result). A tape that reads a value in a way it cannot record refuses the model
//! ([`Refusal`]): it always runs generic.
//!
//! The program runs as machine code from Cranelift ([`jit`]); the compiled tape's interpreter
//! ([`run`]) is the reference it is tested against.
//!
//! The same machinery serves any other function of the state that is generic over
//! [`crate::dynamics::Scalar`]: a [`Kernel`] is the traced, compiled program of such a function
//! from numbered inputs to outputs (the internal loads of `analysis::loads` are one).
//!
//! Two programs of one structure, from models that differ only in their data (two cases of a
//! sweep), run as a [`Pair`]: one call of two-lane machine code whose lanes read constants of
//! their own evaluates a state of each, each lane with its own program's bits.

mod jit;
mod record;
mod run;

use super::size::{with_size, Size};
use super::{CylinderState, DriveInputs, Workspace};
use crate::model::Model;
pub(crate) use record::Rec;
use std::panic::AssertUnwindSafe;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, OnceLock};

/// Why a model has no program: it runs the generic code.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Refusal {
    /// The traced code read a value in a way the tape cannot record.
    #[error("the equations read a value the program cannot follow ({0})")]
    Untraceable(&'static str),
    /// The generic code failed at the traced state.
    #[error("the equations fail at the traced state")]
    TraceFailed,
    /// A master adds forces to passive cylinders (their offsets are not inputs of the program).
    #[error("force offsets are not inputs of the program")]
    ForceOffsets,
    /// The program does not reproduce the generic code at the traced state (a bug, checked
    /// once per trace).
    #[error("the program disagrees with the generic code")]
    Disagrees,
    /// More coordinates than the sizes compiled for a constant size (`with_size!`), or a tape
    /// longer than [`MAX_OPERATIONS`]: there the generic code's loops are the better code, and
    /// machine code would take long to compile.
    #[error("the model is too large for a program")]
    TooLarge,
    /// Cranelift has no back end for this machine, or failed.
    #[error("no machine code for this machine")]
    NoMachineCode,
}

/// The most coordinates a model with a program has (the largest size `with_size!` compiles
/// for).
const MAX_COORDINATES: usize = 12;

/// The longest program compiled (the seed arm's has 812 operations).
const MAX_OPERATIONS: usize = 20_000;

static ENABLED: AtomicBool = AtomicBool::new(true);

/// Whether new simulations use programs (on by default; off with the environment variable
/// `BOOMDYN_RHS=generic`, or [`set_enabled`]): the switch for side-by-side measurements.
pub fn enabled() -> bool {
    static FROM_ENV: std::sync::Once = std::sync::Once::new();
    FROM_ENV.call_once(|| {
        if std::env::var("BOOMDYN_RHS").is_ok_and(|v| v == "generic") {
            ENABLED.store(false, Ordering::Relaxed);
        }
    });
    ENABLED.load(Ordering::Relaxed)
}

/// Switch programs on or off for simulations set up from now on.
#[cfg(any(test, feature = "internals"))]
pub fn set_enabled(on: bool) {
    enabled();
    ENABLED.store(on, Ordering::Relaxed);
}

/// Where a compile started by [`aside`] leaves its outcome.
pub(crate) type Pending<R> = Arc<OnceLock<Result<R, Refusal>>>;

/// Run `compile` (a machine code compile and its check) on a thread of its own, so that the
/// caller goes on with the generic code until the outcome is in the slot; on this thread if no
/// thread can be started. A panic while compiling is caught there and refuses the program.
pub(crate) fn aside<R: Send + Sync + 'static>(
    compile: impl FnOnce() -> Result<R, Refusal> + Send + 'static,
) -> Pending<R> {
    let pending: Pending<R> = Arc::new(OnceLock::new());
    let slot = pending.clone();
    // Shared so that the job comes back if the thread does not start.
    let job = Arc::new(Mutex::new(Some(compile)));
    let taken = job.clone();
    let started = std::thread::Builder::new()
        .name("boomdyn-compile".into())
        .spawn(move || {
            let compile = taken.lock().unwrap_or_else(|e| e.into_inner()).take();
            if let Some(compile) = compile {
                let outcome = std::panic::catch_unwind(AssertUnwindSafe(compile))
                    .unwrap_or(Err(Refusal::NoMachineCode));
                // This thread is the slot's only writer.
                let _ = slot.set(outcome);
            }
        });
    if started.is_err() {
        // The thread never ran, so the job is still there and the slot empty.
        if let Some(compile) = job.lock().unwrap_or_else(|e| e.into_inner()).take() {
            let _ = pending.set(compile());
        }
    }
    pending
}

/// The straight-line program of [`Model::accelerations`] for one model.
#[derive(Debug, Clone)]
pub struct Program {
    coordinates: usize,
    cylinders: usize,
    /// Whether the outputs end with the platform's position and acceleration (a program for
    /// the output samples, [`Program::trace_compiled_for_samples`]).
    platform: bool,
    kernel: Kernel,
}

/// The traced and compiled program of a function generic over [`crate::dynamics::Scalar`]:
/// its input slots in, its outputs out, as the generic code computes them to the bit wherever
/// its guards hold; on one state, or on two at once in the lanes of SSE2 vectors, each lane
/// with the bits of the one-state code.
#[derive(Debug, Clone)]
pub(crate) struct Kernel {
    code: Arc<run::Code>,
    machine: Arc<jit::Machine>,
    lanes: usize,
}

/// A traced [`Kernel`] whose machine code is not compiled yet.
#[derive(Debug)]
pub(crate) struct TracedKernel {
    code: run::Code,
    lanes: usize,
}

impl TracedKernel {
    /// Compile the machine code (or take that of an earlier kernel of the same structure).
    pub(crate) fn compile(self) -> Result<Kernel, Refusal> {
        let machine = jit::Machine::get(&self.code, self.lanes).ok_or(Refusal::NoMachineCode)?;
        Ok(Kernel {
            code: Arc::new(self.code),
            machine,
            lanes: self.lanes,
        })
    }
}

impl Kernel {
    /// Trace `f` on the inputs `values` (slot k holding `values[k]` at the trace) for machine
    /// code on `lanes` states at once (1 or 2); `f` returns its outputs, or None where it
    /// fails. The kernel if this process has compiled machine code of its structure before,
    /// else the trace to compile ([`TracedKernel::compile`]).
    pub(crate) fn trace(
        values: &[f64],
        lanes: usize,
        f: impl FnOnce(&[Rec]) -> Option<Vec<Rec>>,
    ) -> Result<Result<Kernel, TracedKernel>, Refusal> {
        let (tape, outputs) = record::record(|| {
            let inputs: Vec<Rec> = (values.iter().enumerate())
                .map(|(i, &v)| record::input(i as u32, v))
                .collect();
            f(&inputs).map(|out| out.into_iter().map(record::node).collect::<Vec<u32>>())
        });
        if let Some(reason) = tape.taint {
            return Err(Refusal::Untraceable(reason));
        }
        let outputs = outputs.ok_or(Refusal::TraceFailed)?;
        Kernel::from_tape(&tape, values.len(), &outputs, lanes)
    }

    fn from_tape(
        tape: &record::Tape,
        inputs: usize,
        outputs: &[u32],
        lanes: usize,
    ) -> Result<Result<Kernel, TracedKernel>, Refusal> {
        let code = run::Code::compile(tape, inputs, outputs);
        if code.instructions().len() > MAX_OPERATIONS {
            return Err(Refusal::TooLarge);
        }
        Ok(match jit::Machine::cached(&code, lanes) {
            Some(machine) => Ok(Kernel {
                code: Arc::new(code),
                machine,
                lanes,
            }),
            None => Err(TracedKernel { code, lanes }),
        })
    }

    /// States evaluated by one [`Kernel::run`].
    pub(crate) fn lanes(&self) -> usize {
        self.lanes
    }

    /// Scratch for [`Kernel::run`]: the input slots, then the outputs, each slot once per lane
    /// (slot k of lane l at `lanes * k + l`).
    pub(crate) fn registers(&self) -> Vec<f64> {
        vec![0.0; self.lanes * (self.code.inputs() + self.code.outputs().len())]
    }

    /// Number of operations of the compiled tape.
    #[cfg(test)]
    pub(crate) fn operations(&self) -> usize {
        self.code.instructions().len()
    }

    /// Run with the inputs in the input slots of `registers` (from [`Kernel::registers`]), the
    /// outputs after them; false if a guard differs from the trace in any lane (then the
    /// outputs are not defined).
    pub(crate) fn run(&self, registers: &mut [f64]) -> bool {
        let (slots, outputs) = registers.split_at_mut(self.lanes * self.code.inputs());
        self.machine.run(&self.code, slots, outputs)
    }

    /// The outputs after a [`Kernel::run`] that returned true (interleaved by lane).
    pub(crate) fn outputs<'r>(&self, registers: &'r [f64]) -> &'r [f64] {
        &registers[self.lanes * self.code.inputs()..]
    }
}

/// Input slots: z, z', (p_A, p_B) of every cylinder, (y_ref, y_ref', y_ref'') of every
/// cylinder.
fn slots(nz: usize, nc: usize) -> (usize, usize, usize) {
    (2 * nz, 2 * nz + 2 * nc, 2 * nz + 5 * nc)
}

/// A traced program whose machine code is not compiled yet, with the state it was traced at
/// (for the check after compiling).
#[derive(Debug)]
pub struct Traced {
    coordinates: usize,
    cylinders: usize,
    platform: bool,
    kernel: TracedKernel,
    z: Vec<f64>,
    zdot: Vec<f64>,
    chamber_pressures: Vec<[f64; 2]>,
    stroke_references: Vec<[f64; 3]>,
    force_offsets: Vec<f64>,
}

impl Traced {
    /// Compile the machine code (about 4 ms on the seed arm) and check the program at the
    /// traced state.
    pub fn compile(self, model: &Model) -> Result<Program, Refusal> {
        let kernel = self.kernel.compile()?;
        Traced::program(
            (self.coordinates, self.cylinders, self.platform),
            kernel,
            model,
            &self.z,
            &self.zdot,
            DriveInputs {
                chamber_pressures: &self.chamber_pressures,
                stroke_references: &self.stroke_references,
                force_offsets: &self.force_offsets,
            },
        )
    }

    /// The program of `kernel` (its coordinates, cylinders and whether it has the platform's
    /// outputs), checked at the traced state.
    fn program(
        (coordinates, cylinders, platform): (usize, usize, bool),
        kernel: Kernel,
        model: &Model,
        z: &[f64],
        zdot: &[f64],
        inputs: DriveInputs<'_, f64>,
    ) -> Result<Program, Refusal> {
        let program = Program {
            coordinates,
            cylinders,
            platform,
            kernel,
        };
        program.check(model, z, zdot, inputs)?;
        Ok(program)
    }
}

impl Program {
    /// Trace the model's accelerations at (z, z', inputs) and compile the tape. The state
    /// should be a typical one (the guards are taken there), away from exact zeros of computed
    /// values: the simulation traces a slightly perturbed initial state.
    #[cfg(any(test, feature = "internals"))]
    pub fn trace(
        model: &Model,
        z: &[f64],
        zdot: &[f64],
        inputs: DriveInputs<'_, f64>,
    ) -> Result<Program, Refusal> {
        match Program::trace_compiled(model, z, zdot, inputs)? {
            Ok(program) => Ok(program),
            Err(traced) => traced.compile(model),
        }
    }

    /// Trace as `Program::trace` does; the program if this process has compiled the machine
    /// code of its structure before (then the trace, about 0.3 ms, is all it costs), else the
    /// trace, to compile ([`Traced::compile`]) when it is worth it.
    pub fn trace_compiled(
        model: &Model,
        z: &[f64],
        zdot: &[f64],
        inputs: DriveInputs<'_, f64>,
    ) -> Result<Result<Program, Traced>, Refusal> {
        Program::trace_with(model, z, zdot, inputs, false)
    }

    /// [`Program::trace_compiled`] of a program for the output samples: its outputs go on with
    /// the platform's position and acceleration ([`Model::platform_position_and_acceleration`]
    /// at z''), read by [`Program::platform`]; the kinematics it shares with the accelerations
    /// (the frames, their sines and cosines) are computed once.
    pub(crate) fn trace_compiled_for_samples(
        model: &Model,
        z: &[f64],
        zdot: &[f64],
        inputs: DriveInputs<'_, f64>,
    ) -> Result<Result<Program, Traced>, Refusal> {
        Program::trace_with(model, z, zdot, inputs, true)
    }

    fn trace_with(
        model: &Model,
        z: &[f64],
        zdot: &[f64],
        inputs: DriveInputs<'_, f64>,
        platform: bool,
    ) -> Result<Result<Program, Traced>, Refusal> {
        let (nz, nc) = (model.coordinates(), model.cylinders.len());
        if inputs.force_offsets.iter().any(|&f| f != 0.0) {
            return Err(Refusal::ForceOffsets);
        }
        if nz > MAX_COORDINATES {
            return Err(Refusal::TooLarge);
        }
        let (pressure_slot, stroke_slot, _) = slots(nz, nc);
        let (tape, outputs) = record::record(|| {
            let slot = |k: usize| k as u32;
            let zr: Vec<Rec> = (0..nz).map(|i| record::input(slot(i), z[i])).collect();
            let vr: Vec<Rec> = (0..nz)
                .map(|i| record::input(slot(nz + i), zdot[i]))
                .collect();
            let pressures: Vec<[Rec; 2]> = (0..nc)
                .map(|c| {
                    let p = inputs.chamber_pressures.get(c).copied().unwrap_or([0.0; 2]);
                    let k = pressure_slot + 2 * c;
                    [
                        record::input(slot(k), p[0]),
                        record::input(slot(k + 1), p[1]),
                    ]
                })
                .collect();
            let strokes: Vec<[f64; 3]> = (0..nc)
                .map(|c| {
                    let r = inputs.stroke_references.get(c).copied().unwrap_or([0.0; 3]);
                    let k = stroke_slot + 3 * c;
                    [0, 1, 2].map(|i| record::parameter(slot(k + i), r[i]))
                })
                .collect();
            let mut ws = Workspace::<Rec>::for_scalar(model);
            let mut out = vec![Rec::from(0.0); nz];
            let traced = DriveInputs {
                chamber_pressures: &pressures,
                stroke_references: &strokes,
                force_offsets: &[],
            };
            model
                .accelerations(&zr, &vr, traced, &mut ws, &mut out)
                .ok()
                .map(|()| {
                    let mut nodes: Vec<u32> = out.iter().map(|&a| record::node(a)).collect();
                    for s in &ws.cylinders {
                        nodes.extend([s.length, s.rate, s.force].map(record::node));
                    }
                    if platform {
                        let (p, a) =
                            model.platform_position_and_acceleration(&zr, &vr, &out, &mut ws);
                        nodes.extend([p[0], p[1], a[0], a[1]].map(record::node));
                    }
                    nodes
                })
        });
        if let Some(reason) = tape.taint {
            return Err(Refusal::Untraceable(reason));
        }
        let outputs = outputs.ok_or(Refusal::TraceFailed)?;
        match Kernel::from_tape(&tape, slots(nz, nc).2, &outputs, 1)? {
            Ok(kernel) => {
                Traced::program((nz, nc, platform), kernel, model, z, zdot, inputs).map(Ok)
            }
            Err(kernel) => Ok(Err(Traced {
                coordinates: nz,
                cylinders: nc,
                platform,
                kernel,
                z: z.to_vec(),
                zdot: zdot.to_vec(),
                chamber_pressures: inputs.chamber_pressures.to_vec(),
                stroke_references: inputs.stroke_references.to_vec(),
                force_offsets: inputs.force_offsets.to_vec(),
            })),
        }
    }

    /// The program against the generic code at the traced state, bit for bit.
    fn check(
        &self,
        model: &Model,
        z: &[f64],
        zdot: &[f64],
        inputs: DriveInputs<'_, f64>,
    ) -> Result<(), Refusal> {
        let nz = self.coordinates;
        let mut ws = Workspace::new(model);
        let mut generic = vec![0.0; nz];
        model
            .accelerations(z, zdot, inputs, &mut ws, &mut generic)
            .map_err(|_| Refusal::TraceFailed)?;
        let mut registers = self.registers();
        let mut out = vec![0.0; nz];
        let mut cylinders = ws.cylinders.clone();
        let same = self.accelerations(z, zdot, inputs, &mut registers, &mut out, &mut cylinders)
            && out
                .iter()
                .zip(&generic)
                .all(|(a, b)| a.to_bits() == b.to_bits())
            && cylinders.iter().zip(&ws.cylinders).all(|(a, b)| {
                a.length.to_bits() == b.length.to_bits()
                    && a.rate.to_bits() == b.rate.to_bits()
                    && a.force.to_bits() == b.force.to_bits()
            })
            && (!self.platform || {
                let (p, a) = model.platform_position_and_acceleration(z, zdot, &generic, &mut ws);
                let bits = |v: [f64; 4]| v.map(f64::to_bits);
                self.platform(&registers).is_some_and(|(q, b)| {
                    bits([q[0], q[1], b[0], b[1]]) == bits([p[0], p[1], a[0], a[1]])
                })
            });
        if same {
            Ok(())
        } else {
            Err(Refusal::Disagrees)
        }
    }

    /// Scratch for [`Program::accelerations`]: the input slots, then the machine's outputs.
    pub fn registers(&self) -> Vec<f64> {
        self.kernel.registers()
    }

    /// z'' into `out` and the length, rate and force of every cylinder into `cylinders`, as
    /// [`Model::accelerations`] gives them (their other fields are left as they are), using
    /// `registers` from [`Program::registers`].
    /// False if a guard differs from the trace (or the inputs hold a force offset): then
    /// nothing is defined and the state is the generic code's.
    pub fn accelerations(
        &self,
        z: &[f64],
        zdot: &[f64],
        inputs: DriveInputs<'_, f64>,
        registers: &mut [f64],
        out: &mut [f64],
        cylinders: &mut [CylinderState],
    ) -> bool {
        let (nz, nc) = (self.coordinates, self.cylinders);
        if inputs.force_offsets.iter().any(|&f| f != 0.0) {
            return false;
        }
        registers[..nz].copy_from_slice(&z[..nz]);
        registers[nz..2 * nz].copy_from_slice(&zdot[..nz]);
        put_drive_inputs(registers, (1, 0), nz, nc, inputs);
        if !self.kernel.run(registers) {
            return false;
        }
        let outputs = self.kernel.outputs(registers);
        out[..nz].copy_from_slice(&outputs[..nz]);
        take_cylinders(outputs, (1, 0), nz, nc, cylinders);
        true
    }

    /// The platform's position (m) and acceleration (m/s^2) after an
    /// [`Program::accelerations`] that returned true, if this is a program for the output
    /// samples ([`Program::trace_compiled_for_samples`]), with the generic code's bits.
    pub(crate) fn platform(&self, registers: &[f64]) -> Option<([f64; 2], [f64; 2])> {
        if !self.platform {
            return None;
        }
        let k = self.coordinates + 3 * self.cylinders;
        let o = self.kernel.outputs(registers).get(k..k + 4)?;
        Some(([o[0], o[1]], [o[2], o[3]]))
    }
}

/// The drive inputs of one state (chamber pressures, stroke references) into its input slots
/// of `lane.1` of `lane.0` lanes (slot k at lanes k + lane).
fn put_drive_inputs(
    slots: &mut [f64],
    (lanes, lane): (usize, usize),
    nz: usize,
    nc: usize,
    drive: DriveInputs<'_, f64>,
) {
    let (pressure_slot, stroke_slot, _) = self::slots(nz, nc);
    let mut put = |k: usize, v: f64| slots[lanes * k + lane] = v;
    for (c, p) in drive.chamber_pressures.iter().take(nc).enumerate() {
        put(pressure_slot + 2 * c, p[0]);
        put(pressure_slot + 2 * c + 1, p[1]);
    }
    for (c, r) in drive.stroke_references.iter().take(nc).enumerate() {
        for (i, &v) in r.iter().enumerate() {
            put(stroke_slot + 3 * c + i, v);
        }
    }
}

/// The length, rate and force of the `nc` cylinders from the outputs of `lane.1` of `lane.0`
/// lanes (after z'').
fn take_cylinders(
    outputs: &[f64],
    (lanes, lane): (usize, usize),
    nz: usize,
    nc: usize,
    cylinders: &mut [CylinderState],
) {
    let value = |k: usize| outputs[lanes * k + lane];
    for (c, s) in cylinders.iter_mut().take(nc).enumerate() {
        let k = nz + 3 * c;
        (s.length, s.rate, s.force) = (value(k), value(k + 1), value(k + 2));
    }
}

/// Two programs of one structure (two sweep cases of one arm that differ in their data) run
/// side by side: one call of two-lane machine code whose lanes read constants of their own
/// evaluates both states, each lane with its program's bits, so that both give what each gives
/// alone. Made by [`Pair::new`] once the machine code is compiled ([`Pair::compile`]).
#[derive(Debug)]
pub(crate) struct Pair {
    code: Arc<run::Code>,
    machine: Arc<jit::Machine>,
    coordinates: usize,
    cylinders: usize,
    /// Both programs' constants, interleaved by lane.
    constants: Vec<f64>,
    /// The input slots, then the outputs, interleaved by lane.
    registers: Vec<f64>,
}

impl Program {
    /// Whether `other` runs the same machine code as this program with other constants (then
    /// the two can run as a [`Pair`]).
    pub(crate) fn pairs_with(&self, other: &Program) -> bool {
        self.coordinates == other.coordinates
            && self.cylinders == other.cylinders
            && self.kernel.lanes == 1
            && other.kernel.lanes == 1
            && (Arc::ptr_eq(&self.kernel.machine, &other.kernel.machine)
                || self.kernel.code.structure() == other.kernel.code.structure())
    }
}

impl Pair {
    /// The pair of `a` and `b` ([`Program::pairs_with`]) if this process has compiled its
    /// machine code ([`Pair::compile`]).
    pub(crate) fn new(a: &Program, b: &Program) -> Option<Pair> {
        let code = &a.kernel.code;
        let machine = jit::Machine::cached_with(code, 2, true)?;
        let (ca, cb) = (code.constants(), b.kernel.code.constants());
        if ca.len() != cb.len() {
            return None;
        }
        let constants = ca.iter().zip(cb).flat_map(|(&x, &y)| [x, y]).collect();
        Some(Pair {
            code: code.clone(),
            machine,
            coordinates: a.coordinates,
            cylinders: a.cylinders,
            constants,
            registers: vec![0.0; 2 * (code.inputs() + code.outputs().len())],
        })
    }

    /// Compile the two-lane machine code with constants per lane of `program`'s structure on a
    /// thread of its own ([`aside`]); [`Pair::new`] finds it when it is done.
    pub(crate) fn compile(program: &Program) -> Pending<()> {
        let code = program.kernel.code.clone();
        aside(move || {
            jit::Machine::get_with(&code, 2, true)
                .map(|_| ())
                .ok_or(Refusal::NoMachineCode)
        })
    }

    /// [`Program::accelerations`] of both states at once, lane l from `states[l]` (z and z'
    /// one after the other, and the drive inputs of its system) into `out[l]` (z'') and
    /// `cylinders[l]`. False if a guard differs from its program's trace in either lane (or an
    /// input holds a force offset): then nothing is defined, and each state is its own
    /// program's or the generic code's.
    pub(crate) fn accelerations(
        &mut self,
        states: [(&[f64], DriveInputs<'_, f64>); 2],
        out: [&mut [f64]; 2],
        cylinders: [&mut [CylinderState]; 2],
    ) -> bool {
        if states
            .iter()
            .any(|(_, inputs)| inputs.force_offsets.iter().any(|&f| f != 0.0))
        {
            return false;
        }
        // At the model's fixed size the interleaving is a few moves.
        with_size!(self.coordinates, size => self.accelerations_sized(size, states, out, cylinders))
    }

    fn accelerations_sized<S: Size>(
        &mut self,
        size: S,
        states: [(&[f64], DriveInputs<'_, f64>); 2],
        out: [&mut [f64]; 2],
        cylinders: [&mut [CylinderState]; 2],
    ) -> bool {
        let (nz, nc) = (size.get(), self.cylinders);
        let inputs = self.code.inputs();
        let (slots, outputs) = self.registers.split_at_mut(2 * inputs);
        let [(xa, da), (xb, db)] = states;
        // z and z' are the first 2 nz slots.
        for (slot, (&a, &b)) in slots[..4 * nz]
            .chunks_exact_mut(2)
            .zip(xa[..2 * nz].iter().zip(&xb[..2 * nz]))
        {
            slot[0] = a;
            slot[1] = b;
        }
        for (lane, drive) in [da, db].into_iter().enumerate() {
            put_drive_inputs(slots, (2, lane), nz, nc, drive);
        }
        if !self
            .machine
            .run_paired(&self.code, &self.constants, slots, outputs)
        {
            return false;
        }
        let [oa, ob] = out;
        for (o, (a, b)) in outputs[..2 * nz]
            .chunks_exact(2)
            .zip(oa[..nz].iter_mut().zip(&mut ob[..nz]))
        {
            (*a, *b) = (o[0], o[1]);
        }
        for (lane, cylinders) in cylinders.into_iter().enumerate() {
            take_cylinders(outputs, (2, lane), nz, nc, cylinders);
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Arm, Formulation};

    /// The seed arm (2 modes per boom) in `formulation`, a state near its pose, and its
    /// program traced there.
    fn seed_program(formulation: Formulation) -> (Model, Vec<f64>, Vec<f64>, Program) {
        let model = Model::compile(&Arm::seed(2, [2e4, 1e4]), formulation).unwrap();
        let nz = model.coordinates();
        let mut z: Vec<f64> = (0..nz).map(|i| 1e-3 * (i as f64 + 1.0)).collect();
        z[..2].copy_from_slice(&[2.09, 0.52]);
        let zd: Vec<f64> = (0..nz).map(|i| 0.01 * (i as f64 + 1.0)).collect();
        let p = Program::trace(&model, &z, &zd, DriveInputs::passive()).unwrap();
        (model, z, zd, p)
    }

    /// The seed arm's programs are no longer than measured in docs/solver.md (seventh round:
    /// 640 operations in paper, 874 in full, from 836 and 970 before the exact zeros were left
    /// out): a change of the equations that makes them longer shows here, to be measured.
    #[test]
    fn the_seed_arms_programs_keep_their_length() {
        for (formulation, most) in [(Formulation::Paper, 640), (Formulation::Full, 874)] {
            let p = seed_program(formulation).3;
            let operations = p.kernel.code.operations();
            assert!(
                operations <= most && operations > most / 2,
                "{formulation:?}: {operations} operations, measured {most}"
            );
        }
    }

    /// The machine code and the interpreter of the compiled tape give the same bits (the
    /// interpreter reads the tape as it is; the machine code is Cranelift's translation of it),
    /// in one lane and in each of two.
    #[test]
    fn machine_code_and_interpreter_agree() {
        for formulation in [Formulation::Paper, Formulation::Full] {
            let (model, mut z, zd, p) = seed_program(formulation);
            let nz = model.coordinates();
            assert!(
                p.kernel.code.operations() > 100 && p.kernel.code.guards() > 0,
                "{formulation:?}"
            );
            z[2] = -2e-3;
            let mut registers = p.registers();
            let mut out = vec![0.0; nz];
            let mut cylinders = Workspace::new(&model).cylinders;
            assert!(p.accelerations(
                &z,
                &zd,
                DriveInputs::passive(),
                &mut registers,
                &mut out,
                &mut cylinders
            ));
            let mut interpreted = p.kernel.code.registers();
            interpreted[..nz].copy_from_slice(&z);
            interpreted[nz..2 * nz].copy_from_slice(&zd);
            assert!(p.kernel.code.run(&mut interpreted));
            for (k, &o) in p.kernel.code.outputs()[..nz].iter().enumerate() {
                assert_eq!(
                    interpreted[o as usize].to_bits(),
                    out[k].to_bits(),
                    "{formulation:?} {k}"
                );
            }
            // The two-lane machine code: this state beside the traced one, each lane the
            // interpreter's.
            let pair = jit::Machine::get(&p.kernel.code, 2).expect("two-lane machine code");
            let code = &p.kernel.code;
            let mut traced_z = z.clone();
            traced_z[2] = 1e-3 * 3.0;
            let lanes = [(z.clone(), zd.clone()), (traced_z, zd.clone())];
            let (inputs, outputs) = (code.inputs(), code.outputs().len());
            let mut slots = vec![0.0; 2 * inputs];
            let mut reference = Vec::new();
            for (lane, (z, zd)) in lanes.iter().enumerate() {
                let mut r = code.registers();
                r[..nz].copy_from_slice(z);
                r[nz..2 * nz].copy_from_slice(zd);
                for k in 0..inputs {
                    slots[2 * k + lane] = r[k];
                }
                assert!(code.run(&mut r));
                reference.push(
                    code.outputs()
                        .iter()
                        .map(|&o| r[o as usize])
                        .collect::<Vec<_>>(),
                );
            }
            let mut out2 = vec![0.0; 2 * outputs];
            assert!(
                pair.run(code, &slots, &mut out2),
                "{formulation:?}: two lanes"
            );
            for (lane, r) in reference.iter().enumerate() {
                for (k, v) in r.iter().enumerate() {
                    assert_eq!(
                        out2[2 * k + lane].to_bits(),
                        v.to_bits(),
                        "{formulation:?} lane {lane} output {k}"
                    );
                }
            }
            // A guard that fails in one lane (z'' of a NaN state) fails the run.
            slots[1] = f64::NAN;
            assert!(
                !pair.run(code, &slots, &mut out2),
                "{formulation:?}: a NaN lane"
            );
        }
    }

    /// Two programs of one structure whose models differ in their data (platform masses) run
    /// as a pair: each lane gives its own program's bits at states of its own, z'' and the
    /// cylinder outputs, with both constants sets in one call; a NaN in one lane fails the
    /// call, and a program of another structure does not pair.
    #[test]
    fn a_pair_gives_each_program_its_own_bits() {
        let model = |mass: f64, formulation: Formulation| {
            let mut arm = Arm::seed(2, [2e4, 1e4]);
            arm.platform.mass = mass;
            Model::compile(&arm, formulation).unwrap()
        };
        let (a, b) = (
            model(95.0, Formulation::Paper),
            model(260.0, Formulation::Paper),
        );
        let nz = a.coordinates();
        let state = |k: f64| {
            let mut z: Vec<f64> = (0..nz).map(|i| 1e-3 * (i as f64 + k)).collect();
            z[..2].copy_from_slice(&[2.0 + 0.05 * k, 0.5 - 0.03 * k]);
            let zd: Vec<f64> = (0..nz).map(|i| 0.01 * (i as f64 - k)).collect();
            (z, zd)
        };
        let trace = |m: &Model, k: f64| {
            let (z, zd) = state(k);
            Program::trace(m, &z, &zd, DriveInputs::passive()).unwrap()
        };
        let (pa, pb) = (trace(&a, 1.0), trace(&b, 2.0));
        assert!(pa.pairs_with(&pb));
        assert!(!pa.pairs_with(&trace(&model(95.0, Formulation::Full), 1.0)));
        jit::Machine::get_with(&pa.kernel.code, 2, true).expect("paired machine code");
        let mut pair = Pair::new(&pa, &pb).expect("the pair");
        let mut cylinders = [Workspace::new(&a).cylinders, Workspace::new(&b).cylinders];
        for k in [0.5, 3.0, -2.0] {
            let ((za, zda), (zb, zdb)) = (state(k), state(2.0 * k + 1.0));
            let xa: Vec<f64> = za.iter().chain(&zda).copied().collect();
            let xb: Vec<f64> = zb.iter().chain(&zdb).copied().collect();
            let (mut oa, mut ob) = (vec![0.0; nz], vec![0.0; nz]);
            let [ca, cb] = &mut cylinders;
            assert!(pair.accelerations(
                [(&xa, DriveInputs::passive()), (&xb, DriveInputs::passive())],
                [&mut oa, &mut ob],
                [ca, cb],
            ));
            for (p, (z, zd), out, cyl) in
                [(&pa, (&za, &zda), &oa, &*ca), (&pb, (&zb, &zdb), &ob, &*cb)]
            {
                let mut registers = p.registers();
                let mut alone = vec![0.0; nz];
                let mut own = cyl.to_vec();
                assert!(p.accelerations(
                    z,
                    zd,
                    DriveInputs::passive(),
                    &mut registers,
                    &mut alone,
                    &mut own
                ));
                assert!(
                    alone
                        .iter()
                        .zip(out)
                        .all(|(x, y)| x.to_bits() == y.to_bits()),
                    "z'' at {k}"
                );
                for (x, y) in own.iter().zip(cyl) {
                    assert_eq!(
                        [x.length, x.rate, x.force].map(f64::to_bits),
                        [y.length, y.rate, y.force].map(f64::to_bits),
                        "cylinders at {k}"
                    );
                }
            }
            // The lanes' constants are their own: the two models' z'' differ.
            assert_ne!(oa, ob);
            let mut bad = xb.clone();
            bad[1] = f64::NAN;
            let (mut oa2, mut ob2) = (vec![0.0; nz], vec![0.0; nz]);
            let [ca, cb] = &mut cylinders;
            assert!(!pair.accelerations(
                [
                    (&xa, DriveInputs::passive()),
                    (&bad, DriveInputs::passive())
                ],
                [&mut oa2, &mut ob2],
                [ca, cb],
            ));
        }
    }
}
