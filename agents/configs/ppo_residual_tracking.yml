# Residual PPO over FTESO-GFTSMC on random references and disturbances.
algo: ppo
env_id: hydroarm/ResidualTracking-v0
n_envs: 8
n_timesteps: 500000
seed: 0
policy: MlpPolicy
normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, gamma: 0.95}
env_kwargs: {}
eval_freq: 50000
eval_episodes: 8
learning_rate: 3.0e-4
n_steps: 512
batch_size: 256
n_epochs: 10
gamma: 0.95
gae_lambda: 0.9
clip_range: 0.2
ent_coef: 0.0
policy_kwargs: {net_arch: [128, 128], log_std_init: -2.0}
