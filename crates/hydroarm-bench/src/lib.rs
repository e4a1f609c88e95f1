//! The criterion benchmarks of the workspace, in `benches/`:
//!
//! - `cargo bench -p hydroarm-bench --bench plant`: one model evaluation and
//!   one RK4 step of the plant;
//! - `cargo bench -p hydroarm-bench --bench lanes`: a block's scenario
//!   sampling, lane by lane and in lanes;
//! - `cargo bench -p hydroarm-bench --bench paper`: the paper-scenario runs,
//!   batched stepping and the batched kernel on each instruction set.
//!
//! The paper bench needs the `env` feature (on by default): with
//! `--no-default-features` the plant and lanes benches build without the
//! environment crate, in about a minute.
//!
//! This library holds no code.
