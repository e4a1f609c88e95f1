# The residual-RL exploration on the `hard` distribution (the runs of the
# exploration table in agents/README.md): residual SAC at residual scales 5,
# 1 and 0.5 N·m, the reward's error scale 1e-3 / 1e-4 rad and the torque
# weight w_u 0.01 / 0.1 / 1, and one residual TD3 run; each on three seeds.
# Its noise draws from chacha8, the default when the table was made
# (docs/changelog.md).
#   python agents/tune.py sweep agents/sweeps/residual_hard.yml --out runs/sweep
base: ../configs/sac_residual_tracking_hard.yml
space:
  variant:
    grid:
      - {name: rs5_e1e-3, n_timesteps: 60000, env_kwargs.residual_scale: 5.0}
      - {name: rs1_e1e-3, n_timesteps: 60000, env_kwargs.residual_scale: 1.0}
      - {name: rs0.5_e1e-3, env_kwargs.residual_scale: 0.5}
      - {name: rs1_e1e-4, env_kwargs.residual_scale: 1.0, env_kwargs.reward.e_scale: 1.0e-4}
      - {name: rs1_e1e-3_wu0.1, env_kwargs.residual_scale: 1.0, env_kwargs.reward.w_u: 0.1}
      - {name: rs5_e1e-3_wu1, env_kwargs.residual_scale: 5.0, env_kwargs.reward.w_u: 1.0}
      - {name: rs5_e1e-4, env_kwargs.residual_scale: 5.0, env_kwargs.reward.e_scale: 1.0e-4}
      - {name: td3_rs1_e1e-3, base: ../configs/td3_residual_tracking_hard.yml,
         env_kwargs.residual_scale: 1.0}
  env_kwargs.ou_generator: {grid: [chacha8]}
  env_kwargs.sensor_noise_generator: {grid: [chacha8]}
seeds: [0, 1, 2]
trial: {timesteps: 30000, max_wall_time: null, cpus: 1}
