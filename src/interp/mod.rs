//! Interpolation kernels used by the completion methods.

pub mod shepard;
pub mod spline;
