# The residual-RL experiment at scale (agents/README.md): SAC-residual with
# the 30-minute config (sac_residual_tracking_hard.yml, residual scale 5 N·m,
# 30 minutes of wall time per run) and the exploration's best variant at its
# budget (residual TD3, residual scale 1 N·m, 30 000 steps), three seeds each.
# The disturbance's noise and the sensor noise draw from splitmix64
# (docs/model.md §8), as its tables' evaluation does.
#   python agents/tune.py sweep agents/sweeps/residual_hard_experiment.yml --out runs/experiment
base: ../configs/sac_residual_tracking_hard.yml
space:
  variant:
    grid:
      - {name: sac-residual-30min, n_timesteps: 1000000, max_wall_time: 1800,
         eval_freq: 25000, env_kwargs.residual_scale: 5.0}
      - {name: td3-residual-rs1, base: ../configs/td3_residual_tracking_hard.yml,
         n_timesteps: 30000, env_kwargs.residual_scale: 1.0}
  env_kwargs.ou_generator: {grid: [splitmix]}
  env_kwargs.sensor_noise_generator: {grid: [splitmix]}
seeds: [0, 1, 2]
trial: {timesteps: 30000, cpus: 1}
