//! The recording number type [`Rec`]: one evaluation of the generic equations over it writes
//! their arithmetic into a [`Tape`], with constants folded and common subexpressions shared as
//! they are recorded.
//!
//! A `Rec` carries its value at the traced state and the node that computes it. Model data
//! (f64) enter as constant nodes, the states as inputs. Folding and sharing keep every result
//! bit for bit: an operation on constants is computed here with the same f64 operation the
//! program would run, identical operations on identical operands are one node, and only
//! identities that are exact in IEEE arithmetic are applied (x * 1, x / 1, x - (+0),
//! x + (-0), -(-x)).
//!
//! Branches that look at values are where a straight-line program could go wrong, so each kind
//! is handled on its own:
//! - max, min and clamp on the real part, and every elementary function, are operations of the
//!   tape (selects, not branches);
//! - a comparison (`<`, `>`, `==`, ..., [`crate::dynamics::Scalar::holds`],
//!   [`crate::dynamics::Scalar::is_exact_zero`] of a computed number) becomes a *guard*: the
//!   program evaluates it and compares it with its outcome at the traced state; if one differs,
//!   that evaluation is not the program's and the caller takes the generic path;
//! - anything else that reads a value (the real part, an ordering, an integer power) *taints*
//!   the tape: the model gets no program and always runs the generic code.
//!
//! Parameters that change between evaluations but arrive as f64 (the stroke references) are
//! handed to the traced code as NaNs with a registered payload, which the tape turns into
//! inputs wherever they meet a `Rec`; their value at the trace is the real one.

use crate::dynamics::scalar::Check;
use num_dual::{DualNum, DualStruct, Mappable};
use rustc_hash::FxHashMap as HashMap;
use std::cell::RefCell;
use std::fmt;
use std::ops::{
    Add, AddAssign, Div, DivAssign, Mul, MulAssign, Neg, Rem, RemAssign, Sub, SubAssign,
};

/// A function of one number that the tape applies as one operation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub(super) enum Fun {
    Sqrt,
    Abs,
    Recip,
    Sin,
    Cos,
    Tan,
    Asin,
    Acos,
    Atan,
    Sinh,
    Cosh,
    Tanh,
    Asinh,
    Acosh,
    Atanh,
    Exp,
    Exp2,
    ExpM1,
    Ln,
    Log2,
    Log10,
    Ln1p,
    Cbrt,
    Signum,
}

impl Fun {
    /// Every function, in the order of the variants (a function's code is its index).
    pub(super) const ALL: [Fun; 24] = [
        Fun::Sqrt,
        Fun::Abs,
        Fun::Recip,
        Fun::Sin,
        Fun::Cos,
        Fun::Tan,
        Fun::Asin,
        Fun::Acos,
        Fun::Atan,
        Fun::Sinh,
        Fun::Cosh,
        Fun::Tanh,
        Fun::Asinh,
        Fun::Acosh,
        Fun::Atanh,
        Fun::Exp,
        Fun::Exp2,
        Fun::ExpM1,
        Fun::Ln,
        Fun::Log2,
        Fun::Log10,
        Fun::Ln1p,
        Fun::Cbrt,
        Fun::Signum,
    ];

    /// The f64 function itself.
    #[inline]
    pub(super) fn apply(self, x: f64) -> f64 {
        match self {
            Fun::Sqrt => x.sqrt(),
            Fun::Abs => x.abs(),
            Fun::Recip => x.recip(),
            Fun::Sin => x.sin(),
            Fun::Cos => x.cos(),
            Fun::Tan => x.tan(),
            Fun::Asin => x.asin(),
            Fun::Acos => x.acos(),
            Fun::Atan => x.atan(),
            Fun::Sinh => x.sinh(),
            Fun::Cosh => x.cosh(),
            Fun::Tanh => x.tanh(),
            Fun::Asinh => x.asinh(),
            Fun::Acosh => x.acosh(),
            Fun::Atanh => x.atanh(),
            Fun::Exp => x.exp(),
            Fun::Exp2 => x.exp2(),
            Fun::ExpM1 => x.exp_m1(),
            Fun::Ln => x.ln(),
            Fun::Log2 => x.log2(),
            Fun::Log10 => x.log10(),
            Fun::Ln1p => x.ln_1p(),
            Fun::Cbrt => x.cbrt(),
            Fun::Signum => x.signum(),
        }
    }
}

/// A function of two numbers that the tape applies as one operation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub(super) enum Fun2 {
    Max,
    Min,
    Atan2,
    Powf,
    Log,
    Rem,
    Hypot,
}

impl Fun2 {
    /// Every function, in the order of the variants (a function's code is its index).
    pub(super) const ALL: [Fun2; 7] = [
        Fun2::Max,
        Fun2::Min,
        Fun2::Atan2,
        Fun2::Powf,
        Fun2::Log,
        Fun2::Rem,
        Fun2::Hypot,
    ];

    /// The f64 function itself.
    #[inline]
    pub(super) fn apply(self, x: f64, y: f64) -> f64 {
        match self {
            Fun2::Max => x.max(y),
            Fun2::Min => x.min(y),
            Fun2::Atan2 => x.atan2(y),
            Fun2::Powf => x.powf(y),
            Fun2::Log => x.log(y),
            Fun2::Rem => x % y,
            Fun2::Hypot => x.hypot(y),
        }
    }
}

/// One node of the tape; operands are earlier nodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub(super) enum Op {
    /// Input slot k.
    Input(u32),
    /// A constant, by its bits.
    Const(u64),
    Add(u32, u32),
    Sub(u32, u32),
    Mul(u32, u32),
    Div(u32, u32),
    Neg(u32),
    Fun(Fun, u32),
    Fun2(Fun2, u32, u32),
    /// x.clamp(lo, hi) with constant bounds (bits).
    Clamp(u32, u64, u64),
}

/// The test of a guard.
#[derive(Debug, Clone, Copy)]
pub(super) enum Test {
    Eq,
    Lt,
    Le,
    Gt,
    Ge,
    /// A test of [`crate::dynamics::Scalar::holds`].
    Holds(Check),
}

impl Test {
    /// Whether the test holds for (a, b).
    #[inline]
    pub(super) fn apply(self, a: f64, b: f64) -> bool {
        match self {
            Test::Eq => a == b,
            Test::Lt => a < b,
            Test::Le => a <= b,
            Test::Gt => a > b,
            Test::Ge => a >= b,
            Test::Holds(check) => check.apply(a, b),
        }
    }
}

/// A decision the traced code took on values: `test(a, b)` came out `expected`.
#[derive(Debug, Clone, Copy)]
pub(super) struct Guard {
    pub test: Test,
    pub a: u32,
    pub b: u32,
    pub expected: bool,
}

/// The recorded evaluation.
#[derive(Debug, Default)]
pub(super) struct Tape {
    pub nodes: Vec<Op>,
    index: HashMap<Op, u32>,
    pub guards: Vec<Guard>,
    /// Why the tape cannot stand for the code (the first reason), if it cannot.
    pub taint: Option<&'static str>,
    /// Parameter payloads (NaN bits) -> (input slot, value at the trace).
    parameters: HashMap<u64, (u32, f64)>,
}

thread_local! {
    static TAPE: RefCell<Option<Tape>> = const { RefCell::new(None) };
}

/// Run `f` with a fresh tape recording every [`Rec`] operation, and return the tape with what
/// `f` returned.
pub(super) fn record<R>(f: impl FnOnce() -> R) -> (Tape, R) {
    TAPE.with(|t| *t.borrow_mut() = Some(Tape::default()));
    let r = f();
    let tape = TAPE.with(|t| t.borrow_mut().take()).unwrap_or_default();
    (tape, r)
}

fn with_tape<R>(f: impl FnOnce(&mut Tape) -> R) -> Option<R> {
    TAPE.with(|t| t.borrow_mut().as_mut().map(f))
}

/// No node: a `Rec` made outside a recording (never used for a program).
const NONE: u32 = u32::MAX;

impl Tape {
    fn push(&mut self, op: Op) -> u32 {
        if let Some(&i) = self.index.get(&op) {
            return i;
        }
        let i = self.nodes.len() as u32;
        self.nodes.push(op);
        self.index.insert(op, i);
        i
    }

    fn constant_of(&self, id: u32) -> Option<f64> {
        match self.nodes.get(id as usize) {
            Some(Op::Const(bits)) => Some(f64::from_bits(*bits)),
            _ => None,
        }
    }

    fn constant(&mut self, x: f64) -> u32 {
        self.push(Op::Const(x.to_bits()))
    }

    /// A node for an f64 entering the arithmetic: a registered parameter or a constant.
    fn operand(&mut self, x: f64) -> (u32, f64) {
        if x.is_nan() {
            if let Some(&(slot, value)) = self.parameters.get(&x.to_bits()) {
                return (self.push(Op::Input(slot)), value);
            }
        }
        (self.constant(x), x)
    }
}

/// Input `slot` with its value at the trace.
pub(super) fn input(slot: u32, value: f64) -> Rec {
    let id = with_tape(|t| t.push(Op::Input(slot))).unwrap_or(NONE);
    Rec { v: value, id }
}

/// The f64 stand-in of parameter input `slot` (a NaN with a payload of its own), whose value at
/// the trace is `value`.
pub(super) fn parameter(slot: u32, value: f64) -> f64 {
    let bits = 0x7ffa_b00d_0000_0000_u64 | u64::from(slot);
    with_tape(|t| t.parameters.insert(bits, (slot, value)));
    f64::from_bits(bits)
}

/// The node of a recorded number (for the outputs).
pub(super) fn node(x: Rec) -> u32 {
    x.id
}

fn taint(reason: &'static str) {
    with_tape(|t| {
        t.taint.get_or_insert(reason);
    });
}

/// A number recorded on the tape: its value at the traced state and the node computing it.
#[derive(Clone, Copy)]
pub(crate) struct Rec {
    v: f64,
    id: u32,
}

impl Rec {
    fn constant(x: f64) -> Rec {
        match with_tape(|t| t.operand(x)) {
            Some((id, v)) => Rec { v, id },
            None => Rec { v: x, id: NONE },
        }
    }

    fn binary(self, other: Rec, op: fn(u32, u32) -> Op, f: fn(f64, f64) -> f64) -> Rec {
        let v = f(self.v, other.v);
        let id = with_tape(|t| {
            if self.id == NONE || other.id == NONE {
                return NONE;
            }
            let (ca, cb) = (t.constant_of(self.id), t.constant_of(other.id));
            if let (Some(a), Some(b)) = (ca, cb) {
                return t.constant(f(a, b));
            }
            let probe = op(0, 0);
            // Identities exact in IEEE arithmetic.
            let is = |c: Option<f64>, bits: u64| c.is_some_and(|c| c.to_bits() == bits);
            let (one, zero, minus_zero) =
                (1.0_f64.to_bits(), 0.0_f64.to_bits(), (-0.0_f64).to_bits());
            match probe {
                Op::Mul(..) if is(cb, one) => return self.id,
                Op::Mul(..) if is(ca, one) => return other.id,
                Op::Div(..) if is(cb, one) => return self.id,
                Op::Sub(..) if is(cb, zero) => return self.id,
                Op::Add(..) if is(cb, minus_zero) => return self.id,
                Op::Add(..) if is(ca, minus_zero) => return other.id,
                _ => {}
            }
            // a + b and a * b are commutative to the bit: one node for both orders.
            let (a, b) = match probe {
                Op::Add(..) | Op::Mul(..) if self.id > other.id => (other.id, self.id),
                _ => (self.id, other.id),
            };
            t.push(op(a, b))
        })
        .unwrap_or(NONE);
        Rec { v, id }
    }

    fn unary(self, fun: Fun) -> Rec {
        let v = fun.apply(self.v);
        let id = with_tape(|t| {
            if self.id == NONE {
                return NONE;
            }
            match t.constant_of(self.id) {
                Some(c) => t.constant(fun.apply(c)),
                None => t.push(Op::Fun(fun, self.id)),
            }
        })
        .unwrap_or(NONE);
        Rec { v, id }
    }

    fn binary_fun(self, other: Rec, fun: Fun2) -> Rec {
        let v = fun.apply(self.v, other.v);
        let id = with_tape(|t| {
            if self.id == NONE || other.id == NONE {
                return NONE;
            }
            match (t.constant_of(self.id), t.constant_of(other.id)) {
                (Some(a), Some(b)) => t.constant(fun.apply(a, b)),
                _ => t.push(Op::Fun2(fun, self.id, other.id)),
            }
        })
        .unwrap_or(NONE);
        Rec { v, id }
    }

    /// Record that `test(self, other)` decided something, and return its outcome at the trace.
    pub(super) fn guard(self, other: Rec, test: Test) -> bool {
        let expected = test.apply(self.v, other.v);
        with_tape(|t| {
            let constant = t.constant_of(self.id).is_some() && t.constant_of(other.id).is_some();
            if !constant && self.id != NONE && other.id != NONE {
                t.guards.push(Guard {
                    test,
                    a: self.id,
                    b: other.id,
                    expected,
                });
            }
        });
        expected
    }
}

impl fmt::Debug for Rec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} (node {})", self.v, self.id)
    }
}

impl fmt::Display for Rec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        taint("a recorded number was formatted");
        write!(f, "{}", self.v)
    }
}

impl From<f64> for Rec {
    fn from(x: f64) -> Rec {
        Rec::constant(x)
    }
}

macro_rules! binary_ops {
    ($($trait:ident $method:ident $assign:ident $assign_method:ident $op:ident $f:expr;)*) => {$(
        impl $trait for Rec {
            type Output = Rec;
            #[inline]
            fn $method(self, other: Rec) -> Rec {
                self.binary(other, Op::$op, $f)
            }
        }
        impl<'a> $trait<&'a Rec> for Rec {
            type Output = Rec;
            #[inline]
            fn $method(self, other: &'a Rec) -> Rec {
                self.binary(*other, Op::$op, $f)
            }
        }
        impl $trait<f64> for Rec {
            type Output = Rec;
            #[inline]
            fn $method(self, other: f64) -> Rec {
                self.binary(Rec::constant(other), Op::$op, $f)
            }
        }
        impl $assign for Rec {
            #[inline]
            fn $assign_method(&mut self, other: Rec) {
                *self = self.binary(other, Op::$op, $f);
            }
        }
        impl $assign<f64> for Rec {
            #[inline]
            fn $assign_method(&mut self, other: f64) {
                *self = self.binary(Rec::constant(other), Op::$op, $f);
            }
        }
    )*};
}

binary_ops! {
    Add add AddAssign add_assign Add |a, b| a + b;
    Sub sub SubAssign sub_assign Sub |a, b| a - b;
    Mul mul MulAssign mul_assign Mul |a, b| a * b;
    Div div DivAssign div_assign Div |a, b| a / b;
}

impl Rem for Rec {
    type Output = Rec;
    fn rem(self, other: Rec) -> Rec {
        self.binary_fun(other, Fun2::Rem)
    }
}
impl<'a> Rem<&'a Rec> for Rec {
    type Output = Rec;
    fn rem(self, other: &'a Rec) -> Rec {
        self.binary_fun(*other, Fun2::Rem)
    }
}
impl Rem<f64> for Rec {
    type Output = Rec;
    fn rem(self, other: f64) -> Rec {
        self.binary_fun(Rec::constant(other), Fun2::Rem)
    }
}
impl RemAssign for Rec {
    fn rem_assign(&mut self, other: Rec) {
        *self = *self % other;
    }
}
impl RemAssign<f64> for Rec {
    fn rem_assign(&mut self, other: f64) {
        *self = *self % other;
    }
}

impl Neg for Rec {
    type Output = Rec;
    #[inline]
    fn neg(self) -> Rec {
        let v = -self.v;
        let id = with_tape(|t| {
            if self.id == NONE {
                return NONE;
            }
            match (t.constant_of(self.id), t.nodes[self.id as usize]) {
                (Some(c), _) => t.constant(-c),
                (None, Op::Neg(x)) => x,
                _ => t.push(Op::Neg(self.id)),
            }
        })
        .unwrap_or(NONE);
        Rec { v, id }
    }
}

/// Equality and order are decisions on values: guards.
impl PartialEq for Rec {
    fn eq(&self, other: &Rec) -> bool {
        self.guard(*other, Test::Eq)
    }
}
impl PartialEq<f64> for Rec {
    fn eq(&self, other: &f64) -> bool {
        self.guard(Rec::constant(*other), Test::Eq)
    }
}

impl PartialOrd for Rec {
    fn partial_cmp(&self, other: &Rec) -> Option<std::cmp::Ordering> {
        taint("a recorded number was ordered");
        self.v.partial_cmp(&other.v)
    }
    fn lt(&self, other: &Rec) -> bool {
        self.guard(*other, Test::Lt)
    }
    fn le(&self, other: &Rec) -> bool {
        self.guard(*other, Test::Le)
    }
    fn gt(&self, other: &Rec) -> bool {
        self.guard(*other, Test::Gt)
    }
    fn ge(&self, other: &Rec) -> bool {
        self.guard(*other, Test::Ge)
    }
}
impl PartialOrd<f64> for Rec {
    fn partial_cmp(&self, other: &f64) -> Option<std::cmp::Ordering> {
        taint("a recorded number was ordered");
        self.v.partial_cmp(other)
    }
    fn lt(&self, other: &f64) -> bool {
        self.guard(Rec::constant(*other), Test::Lt)
    }
    fn le(&self, other: &f64) -> bool {
        self.guard(Rec::constant(*other), Test::Le)
    }
    fn gt(&self, other: &f64) -> bool {
        self.guard(Rec::constant(*other), Test::Gt)
    }
    fn ge(&self, other: &f64) -> bool {
        self.guard(Rec::constant(*other), Test::Ge)
    }
}

impl num_traits::Zero for Rec {
    fn zero() -> Rec {
        Rec::constant(0.0)
    }
    fn is_zero(&self) -> bool {
        *self == 0.0
    }
}
impl num_traits::One for Rec {
    fn one() -> Rec {
        Rec::constant(1.0)
    }
}
impl num_traits::Num for Rec {
    type FromStrRadixErr = <f64 as num_traits::Num>::FromStrRadixErr;
    fn from_str_radix(s: &str, radix: u32) -> Result<Rec, Self::FromStrRadixErr> {
        f64::from_str_radix(s, radix).map(Rec::constant)
    }
}
impl num_traits::Signed for Rec {
    fn abs(&self) -> Rec {
        self.unary(Fun::Abs)
    }
    fn abs_sub(&self, _other: &Rec) -> Rec {
        taint("abs_sub");
        Rec::constant(f64::NAN)
    }
    fn signum(&self) -> Rec {
        self.unary(Fun::Signum)
    }
    fn is_positive(&self) -> bool {
        *self > 0.0
    }
    fn is_negative(&self) -> bool {
        *self < 0.0
    }
}
impl num_traits::Inv for Rec {
    type Output = Rec;
    fn inv(self) -> Rec {
        self.unary(Fun::Recip)
    }
}
impl num_traits::FromPrimitive for Rec {
    fn from_i64(n: i64) -> Option<Rec> {
        Some(Rec::constant(n as f64))
    }
    fn from_u64(n: u64) -> Option<Rec> {
        Some(Rec::constant(n as f64))
    }
    fn from_f64(n: f64) -> Option<Rec> {
        Some(Rec::constant(n))
    }
}
impl std::iter::Sum for Rec {
    fn sum<I: Iterator<Item = Rec>>(iter: I) -> Rec {
        // As f64's Sum: from -0.0.
        iter.fold(Rec::constant(-0.0), |a, b| a + b)
    }
}
impl std::iter::Product for Rec {
    fn product<I: Iterator<Item = Rec>>(iter: I) -> Rec {
        iter.fold(Rec::constant(1.0), |a, b| a * b)
    }
}

impl DualStruct for Rec {
    type Real = f64;
    type Inner = f64;
    fn re(&self) -> f64 {
        taint("the real part of a recorded number was read");
        self.v
    }
    fn from_inner(inner: &f64) -> Rec {
        Rec::constant(*inner)
    }
}
impl Mappable<Rec> for Rec {
    type Output<O> = O;
    fn map_dual<M: Fn(Rec) -> O, O>(self, f: M) -> O {
        f(self)
    }
}

macro_rules! functions {
    ($($method:ident $fun:ident;)*) => {$(
        #[inline]
        fn $method(&self) -> Rec {
            self.unary(Fun::$fun)
        }
    )*};
}

impl DualNum for Rec {
    type Primitive = f64;
    const NDERIV: usize = 0;
    type InnerDual = f64;
    fn from_re(re: f64) -> Rec {
        Rec::constant(re)
    }
    fn scale(self, factor: &f64) -> Rec {
        self * *factor
    }
    functions! {
        recip Recip; sqrt Sqrt; cbrt Cbrt; exp Exp; exp2 Exp2; exp_m1 ExpM1; ln Ln; log2 Log2;
        log10 Log10; ln_1p Ln1p; sin Sin; cos Cos; tan Tan; asin Asin; acos Acos; atan Atan;
        sinh Sinh; cosh Cosh; tanh Tanh; asinh Asinh; acosh Acosh; atanh Atanh;
    }
    fn powi(&self, _n: i32) -> Rec {
        // f64::powi is not a fixed sequence of products: not recorded.
        taint("powi");
        Rec::constant(f64::NAN)
    }
    fn powf(&self, n: f64) -> Rec {
        self.binary_fun(Rec::constant(n), Fun2::Powf)
    }
    fn log(&self, base: f64) -> Rec {
        self.binary_fun(Rec::constant(base), Fun2::Log)
    }
    fn sin_cos(&self) -> (Rec, Rec) {
        (self.unary(Fun::Sin), self.unary(Fun::Cos))
    }
    fn atan2(&self, other: Rec) -> Rec {
        self.binary_fun(other, Fun2::Atan2)
    }
    fn sph_j0(&self) -> Rec {
        taint("sph_j0");
        Rec::constant(f64::NAN)
    }
    fn sph_j1(&self) -> Rec {
        taint("sph_j1");
        Rec::constant(f64::NAN)
    }
    fn sph_j2(&self) -> Rec {
        taint("sph_j2");
        Rec::constant(f64::NAN)
    }
}

impl crate::dynamics::Scalar for Rec {
    fn max_real(self, floor: f64) -> Rec {
        self.binary_fun(Rec::constant(floor), Fun2::Max)
    }
    fn clamp_real(self, lo: f64, hi: f64) -> Rec {
        let v = self.v.clamp(lo, hi);
        let id = with_tape(|t| match t.constant_of(self.id) {
            _ if self.id == NONE => NONE,
            Some(c) => t.constant(c.clamp(lo, hi)),
            None => t.push(Op::Clamp(self.id, lo.to_bits(), hi.to_bits())),
        })
        .unwrap_or(NONE);
        Rec { v, id }
    }
    fn is_exact_zero(self) -> bool {
        self.guard(Rec::constant(0.0), Test::Eq)
    }
    fn holds(self, other: Rec, check: Check) -> bool {
        self.guard(other, Test::Holds(check))
    }
    fn hypot(self, other: Rec) -> Rec {
        self.binary_fun(other, Fun2::Hypot)
    }
}
