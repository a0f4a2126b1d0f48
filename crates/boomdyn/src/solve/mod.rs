//! Solvers (placeholder while the integrator is written).
