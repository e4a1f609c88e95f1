//! What a reference trajectory gives at one instant, [`RefSample`]: a module
//! of its own, so that both the trajectories (`reference`) and the piecewise
//! quintics they are built from (`quintic`) use it while only `reference`
//! uses `quintic`.

use nalgebra::Vector2;

/// The desired joint angles and their first two time derivatives at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RefSample {
    /// Desired joint angles `θd` (rad).
    pub theta_d: Vector2<f64>,
    /// Desired joint velocities `θ̇d` (rad/s).
    pub theta_d_dot: Vector2<f64>,
    /// Desired joint accelerations `θ̈d` (rad/s²).
    pub theta_d_ddot: Vector2<f64>,
}

impl RefSample {
    /// At rest at `theta_d`: zero velocity and acceleration.
    pub fn at_rest(theta_d: Vector2<f64>) -> Self {
        Self {
            theta_d,
            theta_d_dot: Vector2::zeros(),
            theta_d_ddot: Vector2::zeros(),
        }
    }
}
