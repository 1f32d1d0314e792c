//! Interpolation kernels used by the completion methods.

pub mod halfvec;
pub mod lobe;
pub mod pchip;
pub mod shepard;
pub mod smooth;
pub mod spline;
pub mod vexp;
