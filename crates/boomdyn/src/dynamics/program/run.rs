//! The compiled tape: the operations that an output or a guard needs (dead code removed), in
//! tape order, on numbered registers (the inputs first, then the constants, then one register
//! per operation), with a register interpreter as the reference for the machine code.
//!
//! The interpreter was measured as the executor and not kept for it: on the seed arm (812
//! operations) it took 4.6 us per evaluation against 0.45 us for the generic code, the branch
//! of every operation being unpredictable (docs/solver.md).

pub(super) use super::record::Test;
use super::record::{Fun, Fun2, Op, Tape};
use crate::dynamics::scalar::Check;

/// One operation; operands are register numbers, the result goes to the next register.
#[derive(Debug, Clone, Copy)]
pub(super) enum Ins {
    Add(u32, u32),
    Sub(u32, u32),
    Mul(u32, u32),
    Div(u32, u32),
    Neg(u32),
    Fun(Fun, u32),
    Fun2(Fun2, u32, u32),
    Clamp(u32, f64, f64),
}

/// A guard on registers.
#[derive(Debug, Clone, Copy)]
pub(super) struct Guard {
    pub test: Test,
    pub a: u32,
    pub b: u32,
    pub expected: bool,
}

/// The program: registers, operations, guards and outputs.
#[derive(Debug, Clone)]
pub(super) struct Code {
    inputs: usize,
    /// Inputs and constants, the first registers.
    initial: Vec<f64>,
    instructions: Vec<Ins>,
    guards: Vec<Guard>,
    outputs: Vec<u32>,
}

impl Code {
    /// Compile `tape` with `inputs` input slots for the output nodes `outputs`.
    pub fn compile(tape: &Tape, inputs: usize, outputs: &[u32]) -> Code {
        let nodes = &tape.nodes;
        let mut live = vec![false; nodes.len()];
        for &o in outputs {
            live[o as usize] = true;
        }
        for g in &tape.guards {
            live[g.a as usize] = true;
            live[g.b as usize] = true;
        }
        for i in (0..nodes.len()).rev() {
            if !live[i] {
                continue;
            }
            let mut mark = |k: u32| live[k as usize] = true;
            match nodes[i] {
                Op::Input(_) | Op::Const(_) => {}
                Op::Add(a, b) | Op::Sub(a, b) | Op::Mul(a, b) | Op::Div(a, b) => {
                    mark(a);
                    mark(b);
                }
                Op::Fun2(_, a, b) => {
                    mark(a);
                    mark(b);
                }
                Op::Neg(a) | Op::Fun(_, a) | Op::Clamp(a, ..) => mark(a),
            }
        }
        let mut register = vec![u32::MAX; nodes.len()];
        let mut initial = vec![0.0; inputs];
        for (i, op) in nodes.iter().enumerate() {
            match *op {
                Op::Input(slot) => register[i] = slot,
                Op::Const(bits) if live[i] => {
                    register[i] = initial.len() as u32;
                    initial.push(f64::from_bits(bits));
                }
                _ => {}
            }
        }
        let mut next = initial.len() as u32;
        let mut instructions = Vec::new();
        for (i, op) in nodes.iter().enumerate() {
            if !live[i] {
                continue;
            }
            let r = |k: u32| register[k as usize];
            let ins = match *op {
                Op::Input(_) | Op::Const(_) => continue,
                Op::Add(a, b) => Ins::Add(r(a), r(b)),
                Op::Sub(a, b) => Ins::Sub(r(a), r(b)),
                Op::Mul(a, b) => Ins::Mul(r(a), r(b)),
                Op::Div(a, b) => Ins::Div(r(a), r(b)),
                Op::Neg(a) => Ins::Neg(r(a)),
                Op::Fun(f, a) => Ins::Fun(f, r(a)),
                Op::Fun2(f, a, b) => Ins::Fun2(f, r(a), r(b)),
                Op::Clamp(a, lo, hi) => Ins::Clamp(r(a), f64::from_bits(lo), f64::from_bits(hi)),
            };
            instructions.push(ins);
            register[i] = next;
            next += 1;
        }
        let guards = tape
            .guards
            .iter()
            .map(|g| Guard {
                test: g.test,
                a: register[g.a as usize],
                b: register[g.b as usize],
                expected: g.expected,
            })
            .collect();
        Code {
            inputs,
            initial,
            instructions,
            guards,
            outputs: outputs.iter().map(|&o| register[o as usize]).collect(),
        }
    }

    /// Everything of the program but the values of its constants, as numbers: programs of
    /// equal structure run the same machine code.
    pub fn structure(&self) -> Vec<u64> {
        let mut key = vec![self.inputs as u64, self.initial.len() as u64];
        let pair = |a: u32, b: u32| (u64::from(a) << 32) | u64::from(b);
        for ins in &self.instructions {
            match *ins {
                Ins::Add(a, b) => key.extend([1, pair(a, b)]),
                Ins::Sub(a, b) => key.extend([2, pair(a, b)]),
                Ins::Mul(a, b) => key.extend([3, pair(a, b)]),
                Ins::Div(a, b) => key.extend([4, pair(a, b)]),
                Ins::Neg(a) => key.extend([5, u64::from(a)]),
                Ins::Fun(f, a) => key.extend([6, f as u64, u64::from(a)]),
                Ins::Fun2(f, a, b) => key.extend([7, f as u64, pair(a, b)]),
                Ins::Clamp(a, lo, hi) => key.extend([8, u64::from(a), lo.to_bits(), hi.to_bits()]),
            }
        }
        for g in &self.guards {
            let test = match g.test {
                Test::Eq => 1,
                Test::Lt => 2,
                Test::Le => 3,
                Test::Gt => 4,
                Test::Ge => 5,
                Test::Holds(Check::Finite) => 6,
                Test::Holds(Check::FiniteAbove) => 7,
            };
            key.extend([test, pair(g.a, g.b), u64::from(g.expected)]);
        }
        key.extend(self.outputs.iter().map(|&o| u64::from(o)));
        key
    }

    /// Number of input slots.
    pub fn inputs(&self) -> usize {
        self.inputs
    }

    /// The constants, registers `inputs()..`.
    pub fn constants(&self) -> &[f64] {
        &self.initial[self.inputs..]
    }

    /// The operations; operation k writes register `inputs() + constants().len() + k`.
    pub fn instructions(&self) -> &[Ins] {
        &self.instructions
    }

    /// Number of registers.
    pub fn registers_len(&self) -> usize {
        self.initial.len() + self.instructions.len()
    }

    /// The guards.
    pub fn guard_list(&self) -> &[Guard] {
        &self.guards
    }

    /// Registers with the constants loaded (inputs zero), for [`Code::run`].
    #[cfg(test)]
    pub fn registers(&self) -> Vec<f64> {
        let mut r = self.initial.clone();
        r.resize(self.initial.len() + self.instructions.len(), 0.0);
        r
    }

    /// The output registers.
    pub fn outputs(&self) -> &[u32] {
        &self.outputs
    }

    /// Number of operations.
    #[cfg(test)]
    pub fn operations(&self) -> usize {
        self.instructions.len()
    }

    /// Number of guards.
    #[cfg(test)]
    pub fn guards(&self) -> usize {
        self.guards.len()
    }

    /// Interpret on `registers` (from [`Code::registers`], inputs filled in); false if a guard
    /// differs from the trace.
    #[cfg(test)]
    pub fn run(&self, registers: &mut [f64]) -> bool {
        let first = self.initial.len();
        let r = &mut registers[..first + self.instructions.len()];
        for (k, ins) in self.instructions.iter().enumerate() {
            let x = |i: u32| r[i as usize];
            let v = match *ins {
                Ins::Add(a, b) => x(a) + x(b),
                Ins::Sub(a, b) => x(a) - x(b),
                Ins::Mul(a, b) => x(a) * x(b),
                Ins::Div(a, b) => x(a) / x(b),
                Ins::Neg(a) => -x(a),
                Ins::Fun(f, a) => f.apply(x(a)),
                Ins::Fun2(f, a, b) => f.apply(x(a), x(b)),
                Ins::Clamp(a, lo, hi) => x(a).clamp(lo, hi),
            };
            r[first + k] = v;
        }
        self.guards
            .iter()
            .all(|g| g.test.apply(r[g.a as usize], r[g.b as usize]) == g.expected)
    }
}
