//! The paper's controllers (docs/model.md §9–§10): extended state observers
//! ([`Eso`], [`FtesoRef29`], [`Fteso`], eq. 22) and the disturbance-free
//! [`StateObserver`], sliding-mode laws ([`Gftsmc`] eqs. 48–53, [`Smc`] eq.
//! 67, [`Ftsmc`] eq. 68), the classical [`Pd`], [`Pid`] and [`Ctc`], the output
//! [`Limiter`] (eqs. 54–55), and [`Baseline`] = observer + law + limiter with
//! its own nominal plant, built by name (`fteso-gftsmc`, `eso-gftsmc`, …).
#![warn(missing_docs)]

mod baseline;
mod error;
mod gains;
mod law;
mod limiter;
pub mod math;
mod observer;

pub use baseline::{
    list_baselines, Baseline, BaselineConfig, Command, CommandLanes, Velocity, PAPER_BASELINES,
};
pub use error::{ControlError, Result};
pub use gains::{GainLanes, Gains, Param, Section, PARAMS};
pub use law::{
    AnyLaw, ClassicalParams, ControlLaw, Ctc, Ftsmc, Gftsmc, LawInput, LawInputLanes, LawKind,
    ModelTerm, Pd, PdGains, Pid, PidGains, SlidingModeParams, Smc,
};
pub use limiter::{Limiter, LimiterParams};
pub use observer::{
    AnyObserver, Eso, Fteso, FtesoRef29, Observer, ObserverKind, ObserverLanes, ObserverParams,
    ObserverRates, ObserverState, RatesLanes, StateObserver,
};
