//! Fixtures shared by the crate's tests.

use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

/// Reproducible numbers uniform in [-1, 1) from `seed`, for random states and directions.
pub fn uniform(seed: u64) -> impl FnMut() -> f64 {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    move || rng.random_range(-1.0..1.0)
}
