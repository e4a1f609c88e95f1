# Gain scheduling on hard (agents/README.md): SAC in `gains` mode and in
# `gains+residual` mode (residual scale 1 N·m) over the tuned FTESO-GFTSMC,
# 30 minutes of wall time per run, three seeds each; three runs at a time on
# a 2-core machine (cpus 0.66 each). The disturbance's noise and the sensor
# noise draw from splitmix64 (docs/model.md §8), as its tables' evaluation does.
#   python agents/tune.py sweep agents/sweeps/gains_hard_experiment.yml --out runs/gains
base: ../configs/sac_gains_tracking_hard.yml
space:
  variant:
    grid:
      - {name: sac-gains-30min, n_timesteps: 1000000, max_wall_time: 1800, eval_freq: 25000}
      - {name: sac-gains-residual-30min, n_timesteps: 1000000, max_wall_time: 1800,
         eval_freq: 25000, env_kwargs.control: gains+residual, env_kwargs.residual_scale: 1.0}
  env_kwargs.ou_generator: {grid: [splitmix]}
  env_kwargs.sensor_noise_generator: {grid: [splitmix]}
seeds: [0, 1, 2]
trial: {timesteps: 30000, cpus: 0.66}
