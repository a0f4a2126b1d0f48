//! The number of coordinates of the right-hand side, as a compile-time constant or a run-time
//! value.
//!
//! The assembly, the factor and the solves loop over the coordinates (n = N + sum n_k, 6 for
//! the seed). For a run-time n those loops are short and their index arithmetic and bounds
//! checks are most of the instructions. Compiled for a constant n (`Fixed<N>`), the compiler
//! unrolls them and removes the checks. `with_size!` picks `Fixed<n>` for the common small sizes
//! and [`Dynamic`] beyond them; both run the same code, so the arithmetic (and every result bit)
//! is the same. Measured (8 200 against 4 600 instructions per `hold` evaluation, 1.1-1.5 times
//! faster by size): see docs/solver.md.

/// A number of coordinates.
pub trait Size: Copy {
    /// The number.
    fn get(self) -> usize;
}

/// A number known at compile time.
#[derive(Debug, Clone, Copy)]
pub struct Fixed<const N: usize>;

impl<const N: usize> Size for Fixed<N> {
    #[inline(always)]
    fn get(self) -> usize {
        N
    }
}

/// A number known at run time.
#[derive(Debug, Clone, Copy)]
pub struct Dynamic(pub usize);

impl Size for Dynamic {
    #[inline(always)]
    fn get(self) -> usize {
        self.0
    }
}

/// Evaluate `$body` with `$size` bound to `Fixed<n>` for the dispatched sizes (2 to 12
/// coordinates: up to six rigid booms, or two or three booms with a few modes each) and to
/// `Dynamic(n)` otherwise. Each dispatched size compiles its own copy of the body.
macro_rules! with_size {
    ($n:expr, $size:ident => $body:expr) => {{
        use $crate::dynamics::size::{Dynamic, Fixed};
        match $n {
            2 => {
                let $size = Fixed::<2>;
                $body
            }
            3 => {
                let $size = Fixed::<3>;
                $body
            }
            4 => {
                let $size = Fixed::<4>;
                $body
            }
            5 => {
                let $size = Fixed::<5>;
                $body
            }
            6 => {
                let $size = Fixed::<6>;
                $body
            }
            7 => {
                let $size = Fixed::<7>;
                $body
            }
            8 => {
                let $size = Fixed::<8>;
                $body
            }
            9 => {
                let $size = Fixed::<9>;
                $body
            }
            10 => {
                let $size = Fixed::<10>;
                $body
            }
            11 => {
                let $size = Fixed::<11>;
                $body
            }
            12 => {
                let $size = Fixed::<12>;
                $body
            }
            n => {
                let $size = Dynamic(n);
                $body
            }
        }
    }};
}
pub(crate) use with_size;
