//! The output buffers of a step: one flat array per quantity, `width`
//! entries per environment, declared once in [`output_buffers!`].

/// Floats per environment in [`Outputs::render_state`].
pub const RENDER_WIDTH: usize = 9;
/// Floats per environment in [`Outputs::reward_terms`].
pub const REWARD_TERMS: usize = 4;

/// Calls `$callback!` with the list of output buffers, each as
/// `name: element type, width per environment (a function of obs_dim), is a matrix`.
///
/// This list is the one place the outputs are declared: [`Outputs`],
/// [`Buffers`], their splitting and length checks here, and the Python
/// binding's arrays are generated from it.
#[macro_export]
macro_rules! output_buffers {
    ($callback:ident) => {
        $callback! {
            /// Observations, `num_envs × obs_dim`.
            obs: f32, |d: usize| d, true;
            /// Rewards.
            rewards: f64, |_d: usize| 1, false;
            /// Episode ended by failure.
            terminated: bool, |_d: usize| 1, false;
            /// Episode ended by the time limit.
            truncated: bool, |_d: usize| 1, false;
            /// Final observations of episodes that ended and were reset in the same step.
            final_obs: f32, |d: usize| d, true;
            /// Whether `final_obs` holds a final observation for the environment.
            has_final: bool, |_d: usize| 1, false;
            /// The step's unweighted reward terms: `Σ_j mean|e_j|` (rad),
            /// `Σ_j mean(τ_j/φ)²`, `Σ_j (a_j − a_prev,j)²`, `Σ_j mean|τ_j θ̇_j|` (W);
            /// four per environment.
            reward_terms: f64, |_d: usize| $crate::REWARD_TERMS, true;
            /// [`Divergence`](crate::Divergence) code of the step.
            diverged: u8, |_d: usize| 1, false;
            /// State for rendering: `θ1, θ2, θ̇1, θ̇2, θd1, θd2, τ1, τ2, t`; nine per environment.
            render_state: f64, |_d: usize| $crate::RENDER_WIDTH, true;
        }
    };
}

macro_rules! declare_outputs {
    ($($(#[$doc:meta])* $name:ident : $ty:ty, $width:expr, $matrix:literal;)*) => {
        /// Output buffers of one step, one entry (or a row) per environment.
        #[derive(Debug)]
        pub struct Outputs<'a> {
            $($(#[$doc])* pub $name: &'a mut [$ty],)*
        }

        /// Owned output buffers, for Rust users, tests and benchmarks.
        #[derive(Debug, Clone, Default)]
        pub struct Buffers {
            $($(#[$doc])* pub $name: Vec<$ty>,)*
        }

        impl Buffers {
            /// Buffers sized for `num_envs` environments of observations of `obs_dim`.
            pub fn new(num_envs: usize, obs_dim: usize) -> Self {
                Self {
                    $($name: vec![<$ty>::default(); num_envs * ($width)(obs_dim)],)*
                }
            }

            /// Borrows every buffer.
            pub fn outputs(&mut self) -> Outputs<'_> {
                Outputs { $($name: &mut self.$name,)* }
            }
        }

        impl<'a> Outputs<'a> {
            /// Checks that every buffer holds `num_envs` environments' entries;
            /// the error names the first that does not.
            pub(crate) fn check(&self, num_envs: usize, obs_dim: usize) -> $crate::Result<()> {
                $(
                    let expected = num_envs * ($width)(obs_dim);
                    if self.$name.len() != expected {
                        return Err($crate::EnvError::WrongLength {
                            what: concat!("output buffer `", stringify!($name), "`"),
                            got: self.$name.len(),
                            expected,
                        });
                    }
                )*
                Ok(())
            }

            /// Splits every buffer after the first `mid` environments.
            pub(crate) fn split_at(self, mid: usize, obs_dim: usize) -> (Outputs<'a>, Outputs<'a>) {
                $(let $name = self.$name.split_at_mut(mid * ($width)(obs_dim));)*
                (Outputs { $($name: $name.0,)* }, Outputs { $($name: $name.1,)* })
            }
        }
    };
}

output_buffers!(declare_outputs);

impl Buffers {
    /// Buffers sized for `env`.
    pub fn for_env(env: &super::VecEnv) -> Self {
        Self::new(env.num_envs(), env.obs_dim())
    }
}
