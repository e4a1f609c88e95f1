# Residual TD3 over FTESO-GFTSMC on random references and disturbances.
algo: td3
env_id: hydroarm/ResidualTracking-v0
n_envs: 4
n_timesteps: 200000
seed: 0
policy: MlpPolicy
normalize: {norm_obs: true, norm_reward: false, clip_obs: 10.0}
env_kwargs: {}
eval_freq: 20000
eval_episodes: 8
learning_rate: 1.0e-3
buffer_size: 300000
batch_size: 256
learning_starts: 5000
gamma: 0.95
tau: 0.005
train_freq: 1
gradient_steps: 1
action_noise: {type: normal, sigma: 0.1}
policy_kwargs: {net_arch: [256, 256]}
