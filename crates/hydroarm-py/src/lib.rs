//! `hydroarm._native`: the Python bindings of the hydroarm crates.
//!
//! Thin wrappers only: each binding converts its arguments (`convert`),
//! calls the Rust kernel and maps errors onto the Python exception hierarchy
//! (`errors`). The public Python API is `python/hydroarm/__init__.py`, which
//! re-exports this module; `python/hydroarm/_native.pyi` types it.
#![warn(missing_docs)]

use pyo3::prelude::*;

pub mod convert;
pub mod env;
pub mod errors;
pub mod plant;

/// The `hydroarm._native` extension module.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    errors::register(m)?;
    plant::register(m)?;
    env::register(m)?;
    Ok(())
}
