# Direct PPO (the agent is the controller) on random references and disturbances.
algo: ppo
env_id: hydroarm/Tracking-v0
n_envs: 8
n_timesteps: 500000
seed: 0
policy: MlpPolicy
normalize: {norm_obs: true, norm_reward: true, clip_obs: 10.0, gamma: 0.95}
# e_scale 0.01 rad: errors of a controller learning from scratch are
# 0.01-1 rad, not the baseline's 1e-3. max_error 2π: the reward is always
# negative, so an early termination at the default 1 rad would be a way out
# (there is no termination penalty); with 2π it is far outside any useful motion.
env_kwargs: {reward: {e_scale: 0.01}, max_error: 6.283}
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
policy_kwargs: {net_arch: [128, 128], log_std_init: -0.5}
