# Direct TD3 (the agent is the controller) on random references and disturbances.
algo: td3
env_id: hydroarm/Tracking-v0
n_envs: 4
n_timesteps: 200000
seed: 0
policy: MlpPolicy
normalize: {norm_obs: true, norm_reward: true, gamma: 0.95, clip_obs: 10.0}
# e_scale 0.01 rad: errors of a controller learning from scratch are
# 0.01-1 rad, not the baseline's 1e-3. max_error 2π: the reward is always
# negative, so an early termination at the default 1 rad would be a way out
# (there is no termination penalty); with 2π it is far outside any useful motion.
env_kwargs: {reward: {e_scale: 0.01}, max_error: 6.283}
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
