//! The numerics of the hydroarm kernel, apart from its physics:
//!
//! - [`lanes`]: `L` values in vector registers ([`Lanes`], [`Mask`], [`Pair`]),
//!   the type every batched equation of the plant and control crates is written in;
//! - [`fast`]: polynomial elementary functions over lanes (`sin_cos`, `exp`,
//!   `pow`, `tanh`, …), within a few ulp of libm and the same bits on every target;
//! - [`isa`]: the instruction sets the kernel is compiled for, declared once for
//!   both the `#[target_feature]` copies and the run-time detection.
#![warn(missing_docs)]

pub mod fast;
pub mod isa;
pub mod lanes;

pub use lanes::{Bits, Lanes, Mask, Pair};
