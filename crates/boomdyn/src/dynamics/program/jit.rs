//! Machine code for a compiled tape, by Cranelift.
//!
//! The program becomes one function `fn(inputs, constants: *const f64, outputs: *mut f64) ->
//! u32` without branches: it loads the inputs, computes every operation in SSA values
//! (Cranelift allocates the registers), stores the outputs, and returns nonzero if a
//! comparison guard came out otherwise than at the trace. The constants are read from memory
//! where they are used (as Cranelift reads its own constants from a pool), so that models that
//! differ only in their data (the cases of a sweep) share one machine code: [`Machine::get`]
//! keeps the code of every program structure it compiled (compiling costs about 6 ms, tracing
//! 0.4 ms, on the seed arm). The arithmetic is the tape's, operation for operation:
//! add, subtract, multiply, divide, negate, square root and absolute value are single IEEE
//! instructions (the same bits as Rust's f64 operations, no fused multiply-add); every other
//! function (sin, cos, tanh, max, clamp, ...) calls the Rust f64 function through a wrapper, so
//! that its bits and its NaN rules are Rust's. Guards whose test is an arbitrary function
//! ([`crate::dynamics::Scalar::holds`]) store their operands after the outputs; the caller
//! evaluates them.

use super::record::{Fun, Fun2};
use super::run::{Code, Ins, Test};
use cranelift_codegen::ir::{
    condcodes::FloatCC, types, AbiParam, InstBuilder, MemFlagsData, Value,
};
use cranelift_codegen::settings::{self, Configurable};
use cranelift_frontend::{FunctionBuilder, FunctionBuilderContext};
use cranelift_jit::{JITBuilder, JITModule};
use cranelift_module::{default_libcall_names, Linkage, Module};
use std::collections::HashMap;
use std::sync::{Arc, Mutex};

/// The signature of the generated function.
type Entry = unsafe extern "C" fn(*const f64, *const f64, *mut f64) -> u32;

/// Machine code by program structure ([`Code::structure`]); cleared when it holds
/// [`CACHED`] programs.
static MACHINES: Mutex<Option<HashMap<Vec<u64>, Arc<Machine>>>> = Mutex::new(None);

/// Number of program structures whose code is kept.
const CACHED: usize = 64;

/// The generated function and the memory that holds it.
pub(super) struct Machine {
    module: Option<JITModule>,
    entry: Entry,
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

impl Machine {
    /// Machine code for `code`: compiled, or the code of an earlier program of the same
    /// structure.
    pub fn get(code: &Code) -> Option<Arc<Machine>> {
        let key = code.structure();
        // A poisoned lock only means that another thread panicked while holding it; the map
        // is consistent after every statement, so it is used as it is.
        let cached = |m: &mut Option<HashMap<Vec<u64>, Arc<Machine>>>| {
            m.get_or_insert_with(HashMap::new).get(&key).cloned()
        };
        if let Some(m) = cached(&mut MACHINES.lock().unwrap_or_else(|e| e.into_inner())) {
            return Some(m);
        }
        let machine = Arc::new(Machine::compile(code)?);
        let mut map = MACHINES.lock().unwrap_or_else(|e| e.into_inner());
        let map = map.get_or_insert_with(HashMap::new);
        if map.len() >= CACHED {
            map.clear();
        }
        map.insert(key, machine.clone());
        Some(machine)
    }

    /// Machine code for `code`; None where Cranelift has no back end for this machine or
    /// fails.
    fn compile(code: &Code) -> Option<Machine> {
        let mut flags = settings::builder();
        flags.set("opt_level", "speed").ok()?;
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
        let f1 = module
            .declare_function(
                "boomdyn_function_1",
                Linkage::Import,
                &f64_signature(&module, true, 1),
            )
            .ok()?;
        let f2 = module
            .declare_function(
                "boomdyn_function_2",
                Linkage::Import,
                &f64_signature(&module, true, 2),
            )
            .ok()?;
        let fc = module
            .declare_function(
                "boomdyn_clamp",
                Linkage::Import,
                &f64_signature(&module, false, 3),
            )
            .ok()?;

        let mut function_context = FunctionBuilderContext::new();
        let mut b = FunctionBuilder::new(&mut context.func, &mut function_context);
        let (r1, r2, rc) = (
            module.declare_func_in_func(f1, b.func),
            module.declare_func_in_func(f2, b.func),
            module.declare_func_in_func(fc, b.func),
        );
        let block = b.create_block();
        b.append_block_params_for_function_params(block);
        b.switch_to_block(block);
        b.seal_block(block);
        let parameters = b.block_params(block);
        let (inputs, constants, outputs) = (parameters[0], parameters[1], parameters[2]);
        let memory = MemFlagsData::trusted();
        let offset = |k: usize| i32::try_from(8 * k).ok();

        // Inputs and results are SSA values; a constant is loaded where it is used.
        let mut values: Vec<Option<Value>> = Vec::with_capacity(code.registers_len());
        for k in 0..code.inputs() {
            values.push(Some(b.ins().load(types::F64, memory, inputs, offset(k)?)));
        }
        values.resize(code.inputs() + code.constants().len(), None);
        let first_constant = code.inputs();
        let read = |b: &mut FunctionBuilder, values: &[Option<Value>], i: u32| -> Option<Value> {
            match values[i as usize] {
                Some(v) => Some(v),
                None => {
                    let k = i as usize - first_constant;
                    Some(b.ins().load(types::F64, memory, constants, offset(k)?))
                }
            }
        };
        for ins in code.instructions() {
            let operands = match *ins {
                Ins::Add(a, c)
                | Ins::Sub(a, c)
                | Ins::Mul(a, c)
                | Ins::Div(a, c)
                | Ins::Fun2(_, a, c) => [a, c],
                Ins::Neg(a) | Ins::Fun(_, a) | Ins::Clamp(a, ..) => [a, a],
            };
            let (va, vc) = (
                read(&mut b, &values, operands[0])?,
                read(&mut b, &values, operands[1])?,
            );
            let x = |i: u32| if i == operands[0] { va } else { vc };
            let v = match *ins {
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
                    b.ins().fdiv(one, x(a))
                }
                Ins::Fun(f, a) => {
                    let which = b.ins().iconst(types::I32, f as i64);
                    let call = b.ins().call(r1, &[which, x(a)]);
                    b.inst_results(call)[0]
                }
                Ins::Fun2(f, a, c) => {
                    let which = b.ins().iconst(types::I32, f as i64);
                    let call = b.ins().call(r2, &[which, x(a), x(c)]);
                    b.inst_results(call)[0]
                }
                Ins::Clamp(a, lo, hi) => {
                    let (lo, hi) = (b.ins().f64const(lo), b.ins().f64const(hi));
                    let call = b.ins().call(rc, &[x(a), lo, hi]);
                    b.inst_results(call)[0]
                }
            };
            values.push(Some(v));
        }
        for (k, &o) in code.outputs().iter().enumerate() {
            let v = read(&mut b, &values, o)?;
            b.ins().store(memory, v, outputs, offset(k)?);
        }
        let mut stored = code.outputs().len();
        let mut mismatch = b.ins().iconst(types::I8, 0);
        for g in code.guard_list() {
            let (a, c) = (read(&mut b, &values, g.a)?, read(&mut b, &values, g.b)?);
            let condition = match g.test {
                Test::Eq => FloatCC::Equal,
                Test::Lt => FloatCC::LessThan,
                Test::Le => FloatCC::LessThanOrEqual,
                Test::Gt => FloatCC::GreaterThan,
                Test::Ge => FloatCC::GreaterThanOrEqual,
                Test::Holds(_) => {
                    b.ins().store(memory, a, outputs, offset(stored)?);
                    b.ins().store(memory, c, outputs, offset(stored + 1)?);
                    stored += 2;
                    continue;
                }
            };
            let outcome = b.ins().fcmp(condition, a, c);
            let differs = b.ins().bxor_imm_u(outcome, i64::from(g.expected));
            mismatch = b.ins().bor(mismatch, differs);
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
        })
    }

    /// Run on `inputs` (the program's input slots) into `outputs` (the outputs, then the
    /// operands of the function guards); false if a comparison guard differs from the trace.
    pub fn run(&self, code: &Code, inputs: &[f64], outputs: &mut [f64]) -> bool {
        let constants = code.constants();
        if inputs.len() < code.inputs() || outputs.len() < code.machine_outputs() {
            return false;
        }
        // SAFETY: the function reads `code.inputs()` values from `inputs` and
        // `constants.len()` from `constants`, and writes `code.machine_outputs()` into
        // `outputs`, all checked above (the code is of this structure, `Machine::get`).
        unsafe { (self.entry)(inputs.as_ptr(), constants.as_ptr(), outputs.as_mut_ptr()) == 0 }
    }
}
