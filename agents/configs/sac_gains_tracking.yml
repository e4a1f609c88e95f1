# SAC scheduling FTESO-GFTSMC's gains (the default schedule: the observer's
# bandwidth, the law's k1, psi, varpi per joint) on random references and
# disturbances.
algo: sac
env_id: hydroarm/GainScheduling-v0
n_envs: 4
n_timesteps: 200000
seed: 0
policy: MlpPolicy
normalize: {norm_obs: true, norm_reward: false, clip_obs: 10.0}
env_kwargs: {}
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
policy_kwargs: {net_arch: [256, 256]}
