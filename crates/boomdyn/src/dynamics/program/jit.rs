//! Machine code for a compiled tape, by Cranelift.
//!
//! The program becomes one function `fn(inputs: *const f64, outputs: *mut f64) -> u32` without
//! branches: it loads the inputs, computes every operation in SSA values (Cranelift allocates
//! the registers), stores the outputs, and returns nonzero if a comparison guard came out
//! otherwise than at the trace. The arithmetic is the tape's, operation for operation:
//! add, subtract, multiply, divide, negate, square root and absolute value are single IEEE
//! instructions (the same bits as Rust's f64 operations, no fused multiply-add); every other
//! function (sin, cos, tanh, max, clamp, ...) calls the Rust f64 function through a wrapper, so
//! that its bits and its NaN rules are Rust's. Guards whose test is an arbitrary function
//! ([`crate::dynamics::Scalar::holds`]) store their operands after the outputs; the caller
//! evaluates them.

use super::record::{Fun, Fun2};
use super::run::{Code, Ins, Test};
use cranelift_codegen::ir::{condcodes::FloatCC, types, AbiParam, InstBuilder, MemFlagsData, Value};
use cranelift_codegen::settings::{self, Configurable};
use cranelift_frontend::{FunctionBuilder, FunctionBuilderContext};
use cranelift_jit::{JITBuilder, JITModule};
use cranelift_module::{default_libcall_names, Linkage, Module};

/// The signature of the generated function.
type Entry = unsafe extern "C" fn(*const f64, *mut f64) -> u32;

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
    /// Machine code for `code`; None where Cranelift has no back end for this machine or
    /// fails.
    pub fn compile(code: &Code) -> Option<Machine> {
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
        signature.params.push(AbiParam::new(pointer));
        signature.params.push(AbiParam::new(pointer));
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
            .declare_function("boomdyn_function_1", Linkage::Import, &f64_signature(&module, true, 1))
            .ok()?;
        let f2 = module
            .declare_function("boomdyn_function_2", Linkage::Import, &f64_signature(&module, true, 2))
            .ok()?;
        let fc = module
            .declare_function("boomdyn_clamp", Linkage::Import, &f64_signature(&module, false, 3))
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
        let (inputs, outputs) = (b.block_params(block)[0], b.block_params(block)[1]);
        let memory = MemFlagsData::trusted();
        let offset = |k: usize| i32::try_from(8 * k).ok();

        let mut values: Vec<Value> = Vec::with_capacity(code.registers_len());
        for k in 0..code.inputs() {
            values.push(b.ins().load(types::F64, memory, inputs, offset(k)?));
        }
        for &c in code.constants() {
            values.push(b.ins().f64const(c));
        }
        for ins in code.instructions() {
            let x = |i: u32| values[i as usize];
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
            values.push(v);
        }
        for (k, &o) in code.outputs().iter().enumerate() {
            b.ins().store(memory, values[o as usize], outputs, offset(k)?);
        }
        let mut stored = code.outputs().len();
        let mut mismatch = b.ins().iconst(types::I8, 0);
        for g in code.guard_list() {
            let (a, c) = (values[g.a as usize], values[g.b as usize]);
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
        if inputs.len() < code.inputs() || outputs.len() < code.machine_outputs() {
            return false;
        }
        // SAFETY: the function reads `code.inputs()` values from `inputs` and writes
        // `code.machine_outputs()` into `outputs`, both checked above.
        unsafe { (self.entry)(inputs.as_ptr(), outputs.as_mut_ptr()) == 0 }
    }
}
