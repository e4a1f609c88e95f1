//! Seeded reference trajectories and disturbance torques for the hydroarm
//! environments (docs/model.md §8; Wang et al., J. Mar. Sci. Eng. 2025, 13(6), 1038).
//!
//! The paper's scenario is `θd(t) = [sin t, sin t]` rad under
//! `d_w(t) = [sin(0.2π t), sin(0.4π t)]` N·m. Beyond it, [`ReferenceConfig`]
//! offers multi-sines, C² quintic splines through random way-points and
//! point-to-point moves with quintic time scaling, all with exact `θ̇d`,
//! `θ̈d` and bounded `|θd|`, `|θ̇d|`, `|θ̈d|`; [`DisturbanceConfig`] offers
//! random sinusoids, Ornstein–Uhlenbeck noise, contact loads (steps and
//! pulses at Poisson times), a slow bias, and sums of these.
//!
//! Configs are plain serde data (`{"kind": "…", …}`, unknown fields
//! rejected), validated with errors that name the field. Building draws from
//! a [`ScenarioRng`] (portable ChaCha8; [`stream_rng`] gives one stream per
//! environment); sampling never allocates.
//!
//! ```
//! use hydroarm_scenario::{stream_rng, Scenario, ScenarioConfig};
//!
//! let mut rng = stream_rng(42, 0); // seed 42, environment 0
//! let mut s = Scenario::new(&ScenarioConfig::random_tracking(), 20.0, &mut rng).unwrap();
//! let r = s.sample_reference(1.0);
//! assert!(r.theta_d.amax() <= 1.2 && r.theta_d_dot.amax() <= 2.0);
//! let d = s.sample_disturbance(1.0);
//! assert!(d.iter().all(|x| x.is_finite()));
//! ```
#![warn(missing_docs)]

mod current;
mod disturbance;
mod error;
mod lanes;
mod normal;
mod quintic;
mod range;
mod reference;
mod rng;
mod sample;
mod scenario;
mod sines;

pub use current::{
    ConstantCurrentConfig, CurrentConfig, CurrentSample, CurrentSignal, MAX_CURRENT,
};
pub use disturbance::{
    BiasConfig, Disturbance, DisturbanceConfig, Impulses, ImpulsesConfig, NoiseGenerator,
    OrnsteinUhlenbeck, OrnsteinUhlenbeckConfig, SinesConfig,
};
pub use error::{Result, ScenarioError};
pub use lanes::{DisturbanceLanes, ReferenceLanes, ScenarioLanes, SplineLanes};
pub use nalgebra::Vector2;
pub use normal::{normal_pair, standard_normal};
pub use quintic::QuinticSpline;
pub use range::UniformRange;
pub use reference::{
    MultiSineConfig, PointToPointConfig, RandomSplineConfig, Reference, ReferenceConfig,
};
pub use rng::{stream_rng, ScenarioRng};
pub use sample::RefSample;
pub use scenario::{Scenario, ScenarioConfig};
pub use sines::{SineOscillator, SineSum};
