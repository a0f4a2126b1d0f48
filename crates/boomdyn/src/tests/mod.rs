//! Tests across the layers of the crate, on its internal API: the equations against independent
//! references, the exact Jacobians, the drives, the modal analysis and whole simulations. The
//! tests of the public API are in `crates/boomdyn/tests/`.

mod common;
mod compensation;
mod drives;
mod equations;
mod jacobian;
mod loads;
mod machines;
mod modal;
mod plant;
mod program;
mod simulation;
