//! Machine code for a compiled tape, by Cranelift.
//!
//! The program becomes one function `fn(inputs, constants: *const f64, outputs: *mut f64) ->
//! u32` without branches: it computes every operation in SSA values (Cranelift allocates the
//! registers), stores the outputs, and returns nonzero if a guard came out otherwise than at
//! the trace. The operations come in tape order; each output is stored and each guard tested
//! as soon as its values exist. Inputs and constants are read from memory where
//! they are used (as Cranelift reads its own constants from a pool), so that models that
//! differ only in their data (the cases of a sweep) share one machine code: [`Machine::get`]
//! keeps the code of every program structure it compiled (compiling costs about 4 ms, tracing
//! 0.3 ms, on the seed arm). The arithmetic is the tape's, operation for operation:
//! add, subtract, multiply, divide, negate, square root and absolute value are single IEEE
//! instructions (the same bits as Rust's f64 operations, no fused multiply-add); every other
//! function (sin, cos, tanh, max, clamp, ...) calls the Rust f64 function through a wrapper, so
//! that its bits and its NaN rules are Rust's, except that sin and cos of one operand are one
//! call of glibc's `sincos`, tested to give the same bits. Every guard is a comparison, the
//! checks of [`crate::dynamics::Scalar::holds`] included (`Check::Finite` as |a| != inf,
//! ordered).
//!
//! The same tape also compiles for two states at once, in the two lanes of SSE2 vectors
//! (`lanes = 2`): the packed instructions are IEEE in each lane, functions are called lane by
//! lane, and a guard passes only if it passes in both, so each lane has the one-lane code's
//! bits. The internal loads, whose samples are independent, evaluate two samples per call.
//! Two-lane code can also read constants per lane (`own_constants`, interleaved like the
//! inputs): then two programs of one structure with different constants (two sweep cases) run
//! in one call ([`Machine::run_paired`]).

use super::record::{Fun, Fun2};
use super::run::{Code, Ins, Test};
use crate::dynamics::scalar::Check;
use cranelift_codegen::ir::{
    condcodes::FloatCC, types, AbiParam, InstBuilder, MemFlagsData, StackSlotData, StackSlotKind,
    Value,
};
use cranelift_codegen::settings::{self, Configurable};
use cranelift_frontend::{FunctionBuilder, FunctionBuilderContext};
use cranelift_jit::{JITBuilder, JITModule};
use cranelift_module::{default_libcall_names, Linkage, Module};
use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

/// The signature of the generated function.
type Entry = unsafe extern "C" fn(*const f64, *const f64, *mut f64) -> u32;

/// Machine code by program structure ([`Code::structure`]) and lanes, set once its compile
/// is done (None if it failed); cleared when it holds [`CACHED`] programs. A structure that
/// another thread is compiling has its cell already, so that [`Machine::get`] waits for that
/// compile instead of repeating it (the cases of a sweep start on every core at once).
static MACHINES: Mutex<Option<HashMap<Vec<u64>, Compiled>>> = Mutex::new(None);

/// The outcome of one structure's compile, shared by every thread that asks for it.
type Compiled = Arc<OnceLock<Option<Arc<Machine>>>>;

/// Number of program structures whose code is kept.
const CACHED: usize = 64;

/// The generated function and the memory that holds it.
pub(super) struct Machine {
    module: Option<JITModule>,
    entry: Entry,
    /// States evaluated together, one per SIMD lane (1 or 2).
    lanes: usize,
    /// Whether each lane reads constants of its own (two programs of one structure beside each
    /// other: [`Machine::run_paired`]) instead of one set for both.
    own_constants: bool,
}

impl std::fmt::Debug for Machine {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Machine")
    }
}

impl Drop for Machine {
    fn drop(&mut self) {
        if let Some(module) = self.module.take() {
            // SAFETY: the only pointer into the module's memory is `entry`, dropped with it.
            unsafe { module.free_memory() };
        }
    }
}

// SAFETY: the generated code is immutable after finalization and reads and writes only the
// buffers passed to it; the module is only touched again when it is freed.
unsafe impl Send for Machine {}
unsafe impl Sync for Machine {}

extern "C" fn function_1(code: u32, x: f64) -> f64 {
    Fun::ALL[code as usize].apply(x)
}

extern "C" fn function_2(code: u32, x: f64, y: f64) -> f64 {
    Fun2::ALL[code as usize].apply(x, y)
}

extern "C" fn clamp(x: f64, lo: f64, hi: f64) -> f64 {
    x.clamp(lo, hi)
}

#[cfg(all(target_os = "linux", target_env = "gnu"))]
extern "C" {
    /// glibc's sin and cos of one argument in one call.
    fn sincos(x: f64, sin: *mut f64, cos: *mut f64);
}

/// sin x and cos x written through `sin` and `cos`, in one call for the pairs of the tape
/// (elsewhere than on glibc, whose `sincos` the machine code calls itself).
///
/// # Safety
/// `sin` and `cos` point to a writable f64 each.
#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
unsafe extern "C" fn sin_and_cos(x: f64, sin: *mut f64, cos: *mut f64) {
    let (s, c) = sin_cos(x);
    // SAFETY: the caller passes two f64 of its own stack.
    unsafe {
        sin.write(s);
        cos.write(c);
    }
}

/// The function the machine code calls for sin and cos of one operand:
/// `fn(x, sin: *mut f64, cos: *mut f64)`.
fn sin_and_cos_entry() -> *const u8 {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        sincos as *const u8
    }
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    {
        sin_and_cos as *const u8
    }
}

/// (sin x, cos x) with the bits of `f64::sin` and `f64::cos`: on glibc one call of its
/// `sincos`, which shares their argument reduction and polynomials (the test
/// `sincos_has_the_bits_of_sin_and_cos` holds it to that on this machine's libm); elsewhere the
/// two functions. The reference of the machine code's calls (its tests, and the wrapper where
/// there is no glibc).
#[cfg(any(test, not(all(target_os = "linux", target_env = "gnu"))))]
fn sin_cos(x: f64) -> (f64, f64) {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        let (mut s, mut c) = (0.0, 0.0);
        // SAFETY: glibc's sincos writes one f64 through each pointer.
        unsafe { sincos(x, &mut s, &mut c) };
        (s, c)
    }
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    {
        (x.sin(), x.cos())
    }
}

impl Machine {
    /// The machine code of an earlier program of the same structure as `code`, if this
    /// process compiled one.
    pub fn cached(code: &Code, lanes: usize) -> Option<Arc<Machine>> {
        Machine::cached_with(code, lanes, false)
    }

    /// [`Machine::cached`], with constants per lane if `own_constants`.
    pub fn cached_with(code: &Code, lanes: usize, own_constants: bool) -> Option<Arc<Machine>> {
        // A poisoned lock only means that another thread panicked while holding it; the map
        // is consistent after every statement, so it is used as it is.
        let mut map = MACHINES.lock().unwrap_or_else(|e| e.into_inner());
        map.get_or_insert_with(HashMap::new)
            .get(&Machine::key(code, lanes, own_constants))
            .and_then(|cell| cell.get().cloned().flatten())
    }

    fn key(code: &Code, lanes: usize, own_constants: bool) -> Vec<u64> {
        let mut key = code.structure();
        key.extend([lanes as u64, u64::from(own_constants)]);
        key
    }

    /// Machine code for `code` evaluating `lanes` states at once (1, or 2 in the lanes of
    /// SSE2 vectors): compiled, or the code of an earlier program of the same structure, or
    /// (waiting for it) that of a compile of the same structure under way on another thread.
    pub fn get(code: &Code, lanes: usize) -> Option<Arc<Machine>> {
        Machine::get_with(code, lanes, false)
    }

    /// [`Machine::get`], with constants per lane if `own_constants` (two lanes only).
    pub fn get_with(code: &Code, lanes: usize, own_constants: bool) -> Option<Arc<Machine>> {
        let cell = {
            let mut map = MACHINES.lock().unwrap_or_else(|e| e.into_inner());
            let map = map.get_or_insert_with(HashMap::new);
            let key = Machine::key(code, lanes, own_constants);
            if !map.contains_key(&key) && map.len() >= CACHED {
                map.clear();
            }
            map.entry(key).or_default().clone()
        };
        // The lock is not held while compiling: other structures compile meanwhile, and a
        // thread asking for this one blocks here until the first compile is done.
        cell.get_or_init(|| Machine::compile(code, lanes, own_constants).map(Arc::new))
            .clone()
    }

    /// Machine code for `code` on `lanes` states (1 or 2); None where Cranelift has no back
    /// end for this machine or fails.
    ///
    /// With two lanes every value is an F64X2 vector: inputs and outputs are interleaved
    /// (slot k of lane l at 2 k + l), a constant is loaded once and splat, the basic operations
    /// are the packed SSE2 instructions (IEEE in every lane, so each lane has the bits of the
    /// one-lane code), every called function is called once per lane, and a guard holds only
    /// if it holds in both lanes. With `own_constants` each lane reads its own constants,
    /// interleaved like the inputs (constant k of lane l at 2 k + l).
    fn compile(code: &Code, lanes: usize, own_constants: bool) -> Option<Machine> {
        if !(1..=2).contains(&lanes) || (own_constants && lanes != 2) {
            return None;
        }
        let mut flags = settings::builder();
        // Measured side by side (docs/solver.md, eighth round): Cranelift's optimizations
        // ("speed": its e-graph pass) make the one-lane code of the seed arm slower (paper
        // 118-123 ns against 115-117 ns without, full 145-152 against 131-133 ns) and its
        // compile longer; the tape comes with its common subexpressions shared and its
        // constants folded already. In two lanes they cost the pair nothing measurable and make
        // the loads kernel 2-5 % faster.
        let opt_level = if lanes == 1 { "none" } else { "speed" };
        flags.set("opt_level", opt_level).ok()?;
        // The IR verifier took about a third of the compile time (3.8 instead of 5-8 ms on the
        // seed arm); the code it would check is held to the interpreter's bits by the tests
        // and by the check of every program at its traced state.
        flags.set("enable_verifier", "false").ok()?;
        flags.set("use_colocated_libcalls", "false").ok()?;
        flags.set("is_pic", "false").ok()?;
        let isa = cranelift_native::builder()
            .ok()?
            .finish(settings::Flags::new(flags))
            .ok()?;
        let mut builder = JITBuilder::with_isa(isa, default_libcall_names());
        builder.symbol("boomdyn_function_1", function_1 as *const u8);
        builder.symbol("boomdyn_function_2", function_2 as *const u8);
        builder.symbol("boomdyn_clamp", clamp as *const u8);
        builder.symbol("boomdyn_sin_and_cos", sin_and_cos_entry());
        let mut module = JITModule::new(builder);
        let pointer = module.target_config().pointer_type();
        let mut context = module.make_context();
        let signature = &mut context.func.signature;
        for _ in 0..3 {
            signature.params.push(AbiParam::new(pointer));
        }
        signature.returns.push(AbiParam::new(types::I32));

        let f64_signature = |module: &JITModule, code: bool, arguments: usize| {
            let mut s = module.make_signature();
            if code {
                s.params.push(AbiParam::new(types::I32));
            }
            for _ in 0..arguments {
                s.params.push(AbiParam::new(types::F64));
            }
            s.returns.push(AbiParam::new(types::F64));
            s
        };
        let mut import = |name: &str, code: bool, arguments: usize| {
            let signature = f64_signature(&module, code, arguments);
            module
                .declare_function(name, Linkage::Import, &signature)
                .ok()
        };
        let f1 = import("boomdyn_function_1", true, 1)?;
        let f2 = import("boomdyn_function_2", true, 2)?;
        let fc = import("boomdyn_clamp", false, 3)?;
        let mut pair_signature = module.make_signature();
        pair_signature.params.push(AbiParam::new(types::F64));
        pair_signature.params.push(AbiParam::new(pointer));
        pair_signature.params.push(AbiParam::new(pointer));
        let fp = module
            .declare_function("boomdyn_sin_and_cos", Linkage::Import, &pair_signature)
            .ok()?;

        let mut function_context = FunctionBuilderContext::new();
        let mut b = FunctionBuilder::new(&mut context.func, &mut function_context);
        let (r1, r2, rc, rp) = (
            module.declare_func_in_func(f1, b.func),
            module.declare_func_in_func(f2, b.func),
            module.declare_func_in_func(fc, b.func),
            module.declare_func_in_func(fp, b.func),
        );
        // Where sin and cos of one operand are both in the tape, the first of the two calls
        // computes both: half the calls, each of which spills every live value.
        let partners = sin_cos_partners(code.instructions());
        let pair =
            b.create_sized_stack_slot(StackSlotData::new(StackSlotKind::ExplicitSlot, 16, 3));
        let block = b.create_block();
        b.append_block_params_for_function_params(block);
        b.switch_to_block(block);
        b.seal_block(block);
        let parameters = b.block_params(block);
        let (inputs, constants, outputs) = (parameters[0], parameters[1], parameters[2]);
        // Two lanes: not `trusted()`, which also claims alignment to the access size; the
        // buffers are f64 slices, 8-byte aligned, and a 16-byte access must not assume more.
        let memory = if lanes == 1 {
            MemFlagsData::trusted()
        } else {
            MemFlagsData::new().with_notrap()
        };
        let offset = |k: usize| i32::try_from(8 * k).ok();
        let ty = if lanes == 2 { types::F64X2 } else { types::F64 };
        // A scalar as a value of `ty`.
        let widen = |b: &mut FunctionBuilder, v: Value| {
            if lanes == 2 {
                b.ins().splat(types::F64X2, v)
            } else {
                v
            }
        };
        // The lanes of a value, and a value from its lanes.
        let split = |b: &mut FunctionBuilder, v: Value| -> Vec<Value> {
            if lanes == 2 {
                vec![b.ins().extractlane(v, 0), b.ins().extractlane(v, 1)]
            } else {
                vec![v]
            }
        };
        let join = |b: &mut FunctionBuilder, parts: &[Value]| -> Value {
            if lanes == 2 {
                let v = b.ins().scalar_to_vector(types::F64X2, parts[0]);
                b.ins().insertlane(v, parts[1], 1)
            } else {
                parts[0]
            }
        };

        // Results are SSA values; an input or a constant is loaded from memory where it is
        // used, so that only computed values take registers (Cranelift 0.135 does not fold the
        // load into the operation: each use is a load of its own, cheaper than a spill).
        let first = code.inputs() + code.constants().len();
        let mut values: Vec<Option<Value>> = vec![None; code.registers_len()];
        let read = |b: &mut FunctionBuilder, values: &[Option<Value>], i: u32| -> Option<Value> {
            let i = i as usize;
            match values[i] {
                Some(v) => Some(v),
                None if i < code.inputs() => {
                    Some(b.ins().load(ty, memory, inputs, offset(lanes * i)?))
                }
                None if own_constants => {
                    let k = i - code.inputs();
                    Some(b.ins().load(ty, memory, constants, offset(lanes * k)?))
                }
                None => {
                    let k = i - code.inputs();
                    let c = b.ins().load(types::F64, memory, constants, offset(k)?);
                    Some(widen(b, c))
                }
            }
        };
        let events = events(code);
        let mut mismatch = b.ins().iconst(types::I8, 0);
        for step in 0..=code.instructions().len() {
            if let Some(k) = step.checked_sub(1) {
                let ins = code.instructions()[k];
                let operands = operands(ins);
                let (va, vc) = (
                    read(&mut b, &values, operands[0])?,
                    read(&mut b, &values, operands[1])?,
                );
                let x = |i: u32| if i == operands[0] { va } else { vc };
                let v = match ins {
                    Ins::Add(a, c) => b.ins().fadd(x(a), x(c)),
                    Ins::Sub(a, c) => b.ins().fsub(x(a), x(c)),
                    Ins::Mul(a, c) => b.ins().fmul(x(a), x(c)),
                    Ins::Div(a, c) => b.ins().fdiv(x(a), x(c)),
                    Ins::Neg(a) => b.ins().fneg(x(a)),
                    Ins::Fun(Fun::Sqrt, a) => b.ins().sqrt(x(a)),
                    Ins::Fun(Fun::Abs, a) => b.ins().fabs(x(a)),
                    // f64::recip is 1 / x.
                    Ins::Fun(Fun::Recip, a) => {
                        let one = b.ins().f64const(1.0);
                        let one = widen(&mut b, one);
                        b.ins().fdiv(one, x(a))
                    }
                    Ins::Fun(f @ (Fun::Sin | Fun::Cos), a) if partners[k].is_some() => {
                        match values[first + k] {
                            // Computed with its partner.
                            Some(v) => v,
                            None => {
                                let (mut sin, mut cos) = (Vec::new(), Vec::new());
                                for lane in split(&mut b, x(a)) {
                                    let address = b.ins().stack_addr(pointer, pair, 0);
                                    let cos_address = b.ins().stack_addr(pointer, pair, 8);
                                    b.ins().call(rp, &[lane, address, cos_address]);
                                    sin.push(b.ins().load(types::F64, memory, address, 0));
                                    cos.push(b.ins().load(types::F64, memory, address, 8));
                                }
                                let (sin, cos) = (join(&mut b, &sin), join(&mut b, &cos));
                                let (this, other) = if f == Fun::Sin {
                                    (sin, cos)
                                } else {
                                    (cos, sin)
                                };
                                let partner = partners[k]?;
                                values[first + partner] = Some(other);
                                this
                            }
                        }
                    }
                    Ins::Fun(f, a) => {
                        let mut parts = Vec::new();
                        for lane in split(&mut b, x(a)) {
                            let which = b.ins().iconst(types::I32, f as i64);
                            let call = b.ins().call(r1, &[which, lane]);
                            parts.push(b.inst_results(call)[0]);
                        }
                        join(&mut b, &parts)
                    }
                    Ins::Fun2(f, a, c) => {
                        let (la, lc) = (split(&mut b, x(a)), split(&mut b, x(c)));
                        let mut parts = Vec::new();
                        for (la, lc) in la.into_iter().zip(lc) {
                            let which = b.ins().iconst(types::I32, f as i64);
                            let call = b.ins().call(r2, &[which, la, lc]);
                            parts.push(b.inst_results(call)[0]);
                        }
                        join(&mut b, &parts)
                    }
                    Ins::Clamp(a, lo, hi) => {
                        let mut parts = Vec::new();
                        for lane in split(&mut b, x(a)) {
                            let (lo, hi) = (b.ins().f64const(lo), b.ins().f64const(hi));
                            let call = b.ins().call(rc, &[lane, lo, hi]);
                            parts.push(b.inst_results(call)[0]);
                        }
                        join(&mut b, &parts)
                    }
                };
                values[first + k] = Some(v);
            }
            for event in &events[step] {
                match *event {
                    Event::Store(slot, register) => {
                        let v = read(&mut b, &values, register)?;
                        b.ins().store(memory, v, outputs, offset(lanes * slot)?);
                    }
                    Event::Guard(g) => {
                        let g = code.guard_list()[g];
                        let (a, c) = (read(&mut b, &values, g.a)?, read(&mut b, &values, g.b)?);
                        // x64 has no packed "ordered and not equal": "ordered" and "unordered
                        // or not equal" together.
                        let compare =
                            |b: &mut FunctionBuilder, condition, x, y| match (lanes, condition) {
                                (2, FloatCC::OrderedNotEqual) => {
                                    let ordered = b.ins().fcmp(FloatCC::Ordered, x, y);
                                    let unequal = b.ins().fcmp(FloatCC::NotEqual, x, y);
                                    b.ins().band(ordered, unequal)
                                }
                                _ => b.ins().fcmp(condition, x, y),
                            };
                        let outcome = match g.test {
                            Test::Eq => compare(&mut b, FloatCC::Equal, a, c),
                            Test::Lt => compare(&mut b, FloatCC::LessThan, a, c),
                            Test::Le => compare(&mut b, FloatCC::LessThanOrEqual, a, c),
                            Test::Gt => compare(&mut b, FloatCC::GreaterThan, a, c),
                            Test::Ge => compare(&mut b, FloatCC::GreaterThanOrEqual, a, c),
                            // Finite: |a| is ordered and not infinity.
                            Test::Holds(Check::Finite) => {
                                let magnitude = b.ins().fabs(a);
                                let infinity = b.ins().f64const(f64::INFINITY);
                                let infinity = widen(&mut b, infinity);
                                compare(&mut b, FloatCC::OrderedNotEqual, magnitude, infinity)
                            }
                            // Finite and not (a <= b): a > b or b is NaN.
                            Test::Holds(Check::FiniteAbove) => {
                                let magnitude = b.ins().fabs(a);
                                let infinity = b.ins().f64const(f64::INFINITY);
                                let infinity = widen(&mut b, infinity);
                                let finite =
                                    compare(&mut b, FloatCC::OrderedNotEqual, magnitude, infinity);
                                let above = compare(&mut b, FloatCC::UnorderedOrGreaterThan, a, c);
                                b.ins().band(finite, above)
                            }
                        };
                        // Two lanes: the lane masks reduced to "in both lanes as at the trace".
                        let outcome = match (lanes, g.expected) {
                            (1, _) => outcome,
                            (_, true) => b.ins().vall_true(outcome),
                            (_, false) => b.ins().vany_true(outcome),
                        };
                        let differs = b.ins().bxor_imm_u(outcome, i64::from(g.expected));
                        mismatch = b.ins().bor(mismatch, differs);
                    }
                }
            }
        }
        let result = b.ins().uextend(types::I32, mismatch);
        b.ins().return_(&[result]);
        b.finalize(module.target_config());
        let id = module
            .declare_function("program", Linkage::Export, &context.func.signature)
            .ok()?;
        module.define_function(id, &mut context).ok()?;
        module.clear_context(&mut context);
        module.finalize_definitions().ok()?;
        let pointer = module.get_finalized_function(id);
        // SAFETY: the function was defined with exactly this signature.
        let entry = unsafe { std::mem::transmute::<*const u8, Entry>(pointer) };
        Some(Machine {
            module: Some(module),
            entry,
            lanes,
            own_constants,
        })
    }

    /// Run on `inputs` (the program's input slots) into `outputs`; false if a guard differs
    /// from the trace.
    pub fn run(&self, code: &Code, inputs: &[f64], outputs: &mut [f64]) -> bool {
        let constants = code.constants();
        let lanes = self.lanes;
        if self.own_constants
            || inputs.len() < lanes * code.inputs()
            || outputs.len() < lanes * code.outputs().len()
        {
            return false;
        }
        // SAFETY: the function reads `lanes * code.inputs()` values from `inputs` and
        // `constants.len()` from `constants`, and writes `lanes * code.outputs().len()` into
        // `outputs`, all checked above (the code is of this structure, `Machine::get`).
        unsafe { (self.entry)(inputs.as_ptr(), constants.as_ptr(), outputs.as_mut_ptr()) == 0 }
    }

    /// Run machine code with constants per lane ([`Machine::get_with`]) on two programs of
    /// `code`'s structure: `constants` holds both programs' constants interleaved (constant k
    /// of lane l at 2 k + l), `inputs` and `outputs` the slots as in [`Machine::run`]. False if
    /// a guard differs from the trace in either lane, or if the buffers are too short.
    pub fn run_paired(
        &self,
        code: &Code,
        constants: &[f64],
        inputs: &[f64],
        outputs: &mut [f64],
    ) -> bool {
        if !self.own_constants
            || constants.len() < 2 * code.constants().len()
            || inputs.len() < 2 * code.inputs()
            || outputs.len() < 2 * code.outputs().len()
        {
            return false;
        }
        // SAFETY: as in `run`, with two constants per constant slot, checked above.
        unsafe { (self.entry)(inputs.as_ptr(), constants.as_ptr(), outputs.as_mut_ptr()) == 0 }
    }
}

/// For every operation, the other of a pair sin x, cos x of the same operand x (the first sin
/// and the first cos of each operand).
fn sin_cos_partners(instructions: &[Ins]) -> Vec<Option<usize>> {
    let mut partners = vec![None; instructions.len()];
    let mut first: HashMap<(u32, bool), usize> = HashMap::new();
    for (k, ins) in instructions.iter().enumerate() {
        if let Ins::Fun(f @ (Fun::Sin | Fun::Cos), a) = *ins {
            first.entry((a, f == Fun::Sin)).or_insert(k);
        }
    }
    for (&(a, is_sin), &k) in &first {
        if let (true, Some(&cos)) = (is_sin, first.get(&(a, false))) {
            partners[k] = Some(cos);
            partners[cos] = Some(k);
        }
    }
    partners
}

/// The operands of an operation (a unary one's twice).
fn operands(ins: Ins) -> [u32; 2] {
    match ins {
        Ins::Add(a, c) | Ins::Sub(a, c) | Ins::Mul(a, c) | Ins::Div(a, c) | Ins::Fun2(_, a, c) => {
            [a, c]
        }
        Ins::Neg(a) | Ins::Fun(_, a) | Ins::Clamp(a, ..) => [a, a],
    }
}

/// What the machine code does beside the operations.
enum Event {
    /// Store register `.1` into output slot `.0`.
    Store(usize, u32),
    /// Test guard k.
    Guard(usize),
}

/// The events after every operation (index 0: before the first one): an output is stored, and
/// a guard tested, as soon as its registers are computed, so that no value waits in a register
/// for the end. (Computing the operations depth first from the outputs instead of in tape
/// order, to shorten how long values wait, was measured on the seed arm: 777 instead of 839
/// spill moves and no change of the time beyond the noise, so the tape order is kept.)
fn events(code: &Code) -> Vec<Vec<Event>> {
    let first = code.inputs() + code.constants().len();
    let ready = |r: u32| (r as usize + 1).saturating_sub(first);
    let mut events: Vec<Vec<Event>> = (0..=code.instructions().len())
        .map(|_| Vec::new())
        .collect();
    for (slot, &o) in code.outputs().iter().enumerate() {
        events[ready(o)].push(Event::Store(slot, o));
    }
    for (k, g) in code.guard_list().iter().enumerate() {
        events[ready(g.a).max(ready(g.b))].push(Event::Guard(k));
    }
    events
}

#[cfg(test)]
mod tests {
    use super::super::record;
    use super::*;
    use crate::dynamics::Scalar;

    /// Every guard's machine code decides as its test does on the f64 values, NaNs, infinities
    /// and signed zeros included: the program hands a state back exactly when a test differs
    /// from the trace; with two lanes, when it differs in either lane.
    #[test]
    fn guards_decide_as_their_tests() {
        let specials = [
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::MAX,
            -f64::MAX,
            1.0,
            0.5,
            0.0,
            -0.0,
            -1.0,
            f64::MIN_POSITIVE,
        ];
        let tests = [
            Test::Eq,
            Test::Lt,
            Test::Le,
            Test::Gt,
            Test::Ge,
            Test::Holds(Check::Finite),
            Test::Holds(Check::FiniteAbove),
        ];
        for test in tests {
            // Traced where the test holds (1 > 0.5, both finite) and where it fails.
            for (x, y) in [(1.0, 0.5), (0.5, 1.0)] {
                let (tape, outputs) = record::record(|| {
                    let (a, b) = (record::input(0, x), record::input(1, y));
                    let expected = match test {
                        Test::Holds(check) => a.holds(b, check),
                        _ => a.guard(b, test),
                    };
                    (expected, vec![record::node(a + b)])
                });
                let (expected, outputs) = outputs;
                let code = Code::compile(&tape, 2, &outputs);
                let machine = Machine::compile(&code, 1, false).expect("machine code");
                let pair = Machine::compile(&code, 2, false).expect("two-lane machine code");
                for a in specials {
                    for b in specials {
                        let mut out = [0.0];
                        let same = machine.run(&code, &[a, b], &mut out);
                        assert_eq!(
                            same,
                            test.apply(a, b) == expected,
                            "{test:?} traced at ({x}, {y}), run at ({a}, {b})"
                        );
                        // Lane 1 at (a, b), lane 2 at the trace or at (b, a).
                        for (c, d) in [(x, y), (b, a)] {
                            let mut out = [0.0; 2];
                            let same = pair.run(&code, &[a, c, b, d], &mut out);
                            let holds =
                                test.apply(a, b) == expected && test.apply(c, d) == expected;
                            assert_eq!(
                                same, holds,
                                "{test:?} in two lanes at ({a}, {b}), ({c}, {d})"
                            );
                        }
                    }
                }
            }
        }
    }

    /// glibc's sincos gives the bits of f64::sin and f64::cos (which the interpreter and the
    /// generic code call): on random bit patterns, on the ranges the arm's angles and phases
    /// take, on large arguments (the long argument reduction) and on the special values.
    #[test]
    fn sincos_has_the_bits_of_sin_and_cos() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(7);
        let specials = [
            0.0,
            f64::NAN,
            f64::INFINITY,
            f64::MAX,
            f64::MIN_POSITIVE,
            1e-310,
            1e22,
            std::f64::consts::PI,
            std::f64::consts::FRAC_PI_2,
            2.0,
            1e300,
        ];
        let same = |a: f64, b: f64| a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan());
        let mut xs: Vec<f64> = specials.iter().flat_map(|&x| [x, -x]).collect();
        for i in 0..400_000 {
            xs.push(match i % 4 {
                0 => f64::from_bits(rng.random::<u64>()),
                1 => rng.random_range(-10.0..10.0),
                2 => rng.random_range(0.0..1e6),
                _ => rng.random_range(-3.5..3.5),
            });
        }
        for x in xs {
            let (s, c) = sin_cos(x);
            assert!(same(s, x.sin()) && same(c, x.cos()), "at {x:e}");
        }
    }

    /// Two threads asking at once for the machine code of a structure nobody has compiled get
    /// one compile's code: the second waits for the first instead of compiling again.
    #[test]
    fn a_compile_under_way_is_shared() {
        use num_dual::DualNum;
        let (tape, outputs) = record::record(|| {
            let a = record::input(0, 0.25);
            // A structure no other test compiles: 40 chained tanh.
            let mut x = a;
            for _ in 0..40 {
                x = (x * a).tanh();
            }
            vec![record::node(x)]
        });
        let code = Arc::new(Code::compile(&tape, 1, &outputs));
        let start = Arc::new(std::sync::Barrier::new(2));
        let threads: Vec<_> = (0..2)
            .map(|_| {
                let (code, start) = (code.clone(), start.clone());
                std::thread::spawn(move || {
                    start.wait();
                    Machine::get(&code, 1).expect("machine code")
                })
            })
            .collect();
        let machines: Vec<Arc<Machine>> = threads.into_iter().map(|t| t.join().unwrap()).collect();
        assert!(Arc::ptr_eq(&machines[0], &machines[1]));
        assert!(Machine::cached(&code, 1).is_some_and(|m| Arc::ptr_eq(&m, &machines[0])));
    }

    /// Where a tape takes sin and cos of one operand, the machine code computes both in one
    /// call, and every value is still the interpreter's: a pair, a pair with its cos first, a
    /// lone sin and a lone cos, at ordinary and extreme operands.
    #[test]
    fn paired_sin_and_cos_are_the_interpreters() {
        use num_dual::DualNum;
        let (tape, outputs) = record::record(|| {
            let (a, b) = (record::input(0, 0.3), record::input(1, 1.1));
            let ab = a * b;
            let values = [a.sin(), a.cos(), ab.cos(), b.sin(), ab.sin(), (a + b).cos()];
            values.map(record::node).to_vec()
        });
        let code = Code::compile(&tape, 2, &outputs);
        let paired = sin_cos_partners(code.instructions())
            .iter()
            .flatten()
            .count();
        assert_eq!(paired, 4, "two pairs");
        let machine = Machine::compile(&code, 1, false).expect("machine code");
        let pair = Machine::compile(&code, 2, false).expect("two-lane machine code");
        let operands = [
            (0.3, 1.1),
            (-2.5, 0.7),
            (1e8, 3.0),
            (1e300, -1e-300),
            (f64::NAN, 1.0),
        ];
        let interpreted = |a: f64, b: f64| -> Vec<f64> {
            let mut registers = code.registers();
            registers[..2].copy_from_slice(&[a, b]);
            code.run(&mut registers);
            code.outputs()
                .iter()
                .map(|&o| registers[o as usize])
                .collect()
        };
        let same = |m: f64, i: f64| m.to_bits() == i.to_bits() || (m.is_nan() && i.is_nan());
        for (n, &(a, b)) in operands.iter().enumerate() {
            let mut out = [0.0; 6];
            machine.run(&code, &[a, b], &mut out);
            for (k, i) in interpreted(a, b).into_iter().enumerate() {
                assert!(
                    same(out[k], i),
                    "output {k} at ({a}, {b}): {} against {i}",
                    out[k]
                );
            }
            // Two lanes: this pair of operands beside the next one.
            let (c, d) = operands[(n + 1) % operands.len()];
            let mut out = [0.0; 12];
            pair.run(&code, &[a, c, b, d], &mut out);
            for (lane, (x, y)) in [(a, b), (c, d)].into_iter().enumerate() {
                for (k, i) in interpreted(x, y).into_iter().enumerate() {
                    let m = out[2 * k + lane];
                    assert!(
                        same(m, i),
                        "two lanes, lane {lane}, output {k} at ({x}, {y}): {m} against {i}"
                    );
                }
            }
        }
    }
}
