# SAC scheduling the tuned FTESO-GFTSMC's gains (control="gains",
# docs/model.md §12.2) on the `hard` scenario set's distribution
# (agents/evaluate.py): true cd, cm within ±30 % of 1.2 and 1.0, payload
# 0-0.5 kg, sensor noise 1e-4 rad. The base gains are the tuned ones
# (agents/tuned/fteso-gftsmc_hard/best.yml), so a zero action is the tuned
# controller; each step the action scales the observer's bandwidth and the
# law's k1, psi and varpi per joint by a factor in [1/4, 4]. The power term
# (w_p = 0.1 per W) prices the energy beside the tracking error.
algo: sac
env_id: hydroarm/GainScheduling-v0
n_envs: 4
n_timesteps: 60000
seed: 0
policy: MlpPolicy
normalize: {norm_obs: true, norm_reward: false, clip_obs: 10.0}
env_kwargs:
  sensor_noise: 1.0e-4
  randomize: {cd: [0.84, 1.56], cm: [0.7, 1.3], payload_mass: [0.0, 0.5]}
  reward: {w_p: 0.1}
  observer_params: {k1: 172.88790749373032, k2: 5303.612634087342, k3: 60773.70634436062}
  law_params:
    k1: [55.467452310099254, 177.2090312083236]
    k2: [19.608790534089295, 49.02198361472355]
    epsilon: 9.106333537067906
    psi: 3.3859323758882565
    varpi: 64.06585565214368
  limiter: {mu: 6030.894507442793}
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
