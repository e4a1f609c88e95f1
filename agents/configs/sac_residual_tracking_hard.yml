# Residual SAC over FTESO-GFTSMC, trained on the `hard` scenario set's
# distribution (agents/evaluate.py): true cd, cm within ±30 % of 1.2 and 1.0,
# payload 0-0.5 kg, sensor noise 1e-4 rad; the baseline's nominal model stays
# at the defaults. Small networks: ~3x the gradient steps per second of
# [256, 256] on one CPU thread.
algo: sac
env_id: hydroarm/ResidualTracking-v0
n_envs: 4
n_timesteps: 60000
seed: 0
policy: MlpPolicy
normalize: {norm_obs: true, norm_reward: false, clip_obs: 10.0}
env_kwargs:
  sensor_noise: 1.0e-4
  randomize: {cd: [0.84, 1.56], cm: [0.7, 1.3], payload_mass: [0.0, 0.5]}
eval_freq: 20000
eval_episodes: 8
learning_rate: 3.0e-4
buffer_size: 300000
batch_size: 256
learning_starts: 5000
gamma: 0.95
tau: 0.005
train_freq: 1
gradient_steps: 1
ent_coef: auto
policy_kwargs: {net_arch: [64, 64]}
