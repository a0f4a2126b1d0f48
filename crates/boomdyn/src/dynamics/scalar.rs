//! The number type of the right-hand side: f64 for values, [`Dual64`] for exact directional
//! derivatives by forward-mode automatic differentiation.
//!
//! Evaluating g(x) with the dual inputs x + eps v (eps^2 = 0) gives g(x) + eps J(x) v: the
//! Jacobian-vector product exactly, in one evaluation. Model data (lengths, masses, invariants,
//! mode tables, laws) stay f64; states and everything computed from them are [`Scalar`]s.
//! Branches (max, clamp, comparisons, finiteness and definiteness tests) look at real parts, so
//! the derivative is that of the active branch; exactly at a kink of max or clamp it is the mean
//! of the two one-sided derivatives, what a central difference gives there.

use num_dual::{Dual64, DualNum};

/// A real number or a dual number over f64: what the right-hand side is generic over.
pub trait Scalar: DualNum<Primitive = f64> + Copy + nalgebra::Scalar {
    /// max(self, floor), as [`f64::max`] on the real part (a NaN gives `floor`).
    fn max_real(self, floor: f64) -> Self;
    /// self clamped to [lo, hi], as [`f64::clamp`] on the real part.
    fn clamp_real(self, lo: f64, hi: f64) -> Self;
    /// Whether the number is exactly zero, derivative part included (a structural zero).
    fn is_exact_zero(self) -> bool;
    /// Whether `check` holds for the real parts of `self` and `other`: the decisions of the
    /// equations on values (the definiteness and finiteness tests), named so that the
    /// specialized program (`dynamics::program`) records them as guards instead of
    /// losing them.
    #[inline]
    fn holds(self, other: Self, check: Check) -> bool {
        check.apply(self.re(), other.re())
    }
    /// sqrt(self^2 + other^2) without undue overflow or underflow, as [`f64::hypot`] on the
    /// real parts.
    fn hypot(self, other: Self) -> Self;
}

/// A test of the equations on a value (with a second value as its bound), for
/// [`Scalar::holds`]: a closed list, so that the specialized program can compute every test
/// as comparisons in its machine code.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Check {
    /// `a` is finite (`b` is not read).
    Finite,
    /// `a` is finite and above `b`, as `!(a.is_nan() || a <= b || a.is_infinite())` (the
    /// pivot test of the factor: true also for a finite `a` when `b` is NaN).
    FiniteAbove,
}

impl Check {
    /// The outcome for (a, b).
    #[inline]
    pub fn apply(self, a: f64, b: f64) -> bool {
        match self {
            Check::Finite => a.is_finite(),
            Check::FiniteAbove => !(a.is_nan() || a <= b || a.is_infinite()),
        }
    }
}

impl Scalar for f64 {
    #[inline]
    fn max_real(self, floor: f64) -> f64 {
        self.max(floor)
    }
    #[inline]
    fn clamp_real(self, lo: f64, hi: f64) -> f64 {
        self.clamp(lo, hi)
    }
    #[inline]
    fn is_exact_zero(self) -> bool {
        self == 0.0
    }
    #[inline]
    fn hypot(self, other: f64) -> f64 {
        f64::hypot(self, other)
    }
}

impl Scalar for Dual64 {
    #[inline]
    fn max_real(self, floor: f64) -> Dual64 {
        if self.re > floor {
            self
        } else if self.re == floor {
            Dual64::new(floor, 0.5 * self.eps)
        } else {
            Dual64::from_re(floor)
        }
    }
    #[inline]
    fn clamp_real(self, lo: f64, hi: f64) -> Dual64 {
        if self.re < lo {
            Dual64::from_re(lo)
        } else if self.re > hi {
            Dual64::from_re(hi)
        } else if self.re == lo || self.re == hi {
            Dual64::new(self.re, 0.5 * self.eps)
        } else {
            self
        }
    }
    #[inline]
    fn is_exact_zero(self) -> bool {
        self.re == 0.0 && self.eps == 0.0
    }
    /// d hypot(a, b) = (a da + b db) / hypot(a, b); at a = b = 0, where hypot has no
    /// derivative, the derivative part is NaN.
    #[inline]
    fn hypot(self, other: Dual64) -> Dual64 {
        let h = self.re.hypot(other.re);
        Dual64::new(h, (self.re * self.eps + other.re * other.eps) / h)
    }
}

/// The sum of `items` as f64's `Sum` forms it (from -0.0, the exact identity, so that the bits
/// agree), as a plain loop: the iterator's `fold` is a separate generic function that the
/// compiler did not inline into the generic callers (measured: 7-9 % on the right-hand side).
#[inline(always)]
pub(crate) fn sum<T: Scalar>(items: impl Iterator<Item = T>) -> T {
    let mut total = T::from(-0.0);
    for x in items {
        total += x;
    }
    total
}

/// a . b for two plane vectors.
#[inline]
pub(crate) fn dot<T: Scalar>(a: [T; 2], b: [T; 2]) -> T {
    a[0] * b[0] + a[1] * b[1]
}

/// a . b with a constant vector b (gravity, say).
#[inline]
pub(crate) fn dot_f64<T: Scalar>(a: [T; 2], b: [f64; 2]) -> T {
    a[0] * b[0] + a[1] * b[1]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Dual branches carry the derivative of the active branch, the mean at a tie, and agree
    /// with f64 on the value, NaN included.
    #[test]
    fn branches_follow_the_real_part() {
        let x = Dual64::new(2.0, 3.0);
        assert_eq!(x.max_real(1.0).eps, 3.0);
        assert_eq!(x.max_real(5.0).eps, 0.0);
        assert_eq!(x.max_real(2.0).eps, 1.5);
        assert_eq!(Dual64::new(f64::NAN, 1.0).max_real(0.0).re, 0.0);
        assert_eq!(x.clamp_real(-1.0, 1.0).re, 1.0);
        assert_eq!(x.clamp_real(-1.0, 1.0).eps, 0.0);
        assert_eq!(x.clamp_real(-3.0, 3.0).eps, 3.0);
        assert_eq!(x.clamp_real(2.0, 3.0).eps, 1.5);
        assert!(!Dual64::new(0.0, 1.0).is_exact_zero());
        assert!(Dual64::new(0.0, 0.0).is_exact_zero());
        assert!(0.0_f64.is_exact_zero() && (-0.0_f64).is_exact_zero());
    }

    /// The dual hypot has f64's value and the derivative of sqrt(a^2 + b^2) along (da, db),
    /// against a central difference of f64::hypot.
    #[test]
    fn dual_hypot_is_the_directional_derivative() {
        for (a, b, da, db) in [
            (3.0, 4.0, 1.0, 0.0),
            (-1e-3, 2.5, 0.3, -0.7),
            (1e200, 1e200, 1.0, 2.0),
        ] {
            let h = Dual64::new(a, da).hypot(Dual64::new(b, db));
            assert_eq!(h.re.to_bits(), f64::hypot(a, b).to_bits());
            let step = 1e-6 * f64::hypot(a, b);
            let fd = (f64::hypot(a + step * da, b + step * db)
                - f64::hypot(a - step * da, b - step * db))
                / (2.0 * step);
            // The central difference's truncation error is O(step^2) of a curvature 1/h, its
            // rounding about 1e-16 h / step = 1e-10 in relative terms.
            assert!(
                (h.eps - fd).abs() < 1e-8 * (da.abs() + db.abs()),
                "{a} {b}: {} {fd}",
                h.eps
            );
        }
    }
}
