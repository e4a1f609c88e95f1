//! The two-link underwater manipulator of Wang et al. (J. Mar. Sci. Eng. 2025,
//! 13(6), 1038): a planar arm in a vertical plane, rigid body (eq. 1),
//! Morison drag and added mass by strip theory (eqs. 3–15) and equivalent
//! gravity (eq. 16), integrated by classical RK4.
//!
//! ```
//! use hydroarm_plant::{Plant, PlantParams, State};
//! use nalgebra::Vector2;
//!
//! let plant = Plant::new(PlantParams::default()).unwrap();
//! let x = State::from_array([0.0, 0.0, 0.0, 0.0]);
//! let next = plant.rk4_step(&x, &Vector2::zeros(), &Vector2::zeros(), 1e-4);
//! assert!(next.theta_dot[0] < 0.0); // the arm starts to sink
//! ```
#![warn(missing_docs)]

mod drag;
mod error;
mod jacobian;
mod model;
mod params;
mod trig;
mod water;

pub use drag::{signed_square_moments, signed_square_moments_lanes};
pub use error::{PlantError, Result};
pub use jacobian::{abs_moments, Jacobians};
pub use model::{solve_symmetric, Model, Plant, State, StateLanes, Sym};
pub use nalgebra::{Matrix2, Vector2};
pub use params::{AddedMass, PlantParams};
pub use trig::Trig;
pub use water::{Current, Flow, Still, Water, MAX_CURRENT_SPEED};
