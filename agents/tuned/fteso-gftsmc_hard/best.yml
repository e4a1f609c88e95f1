name: tuned-fteso-gftsmc
baseline: fteso-gftsmc
set: hard
env_kwargs:
  ou_generator: splitmix
  sensor_noise_generator: splitmix
objective: constrained
feasible: true
tuning_seeds:
- 20000
- 20023
trials: 300
params:
  observer_params:
    alpha1: 0.7
    alpha2: 0.4
    alpha3: 0.1
    eta1: 0.0001
    eta2: 0.0001
    eta3: 0.0001
    k1: 172.88790749373032
    k2: 5303.612634087342
    k3: 60773.70634436062
  law_params:
    epsilon: 9.106333537067906
    k1:
    - 55.467452310099254
    - 177.2090312083236
    k2:
    - 19.608790534089295
    - 49.02198361472355
    p: 7
    psi: 3.3859323758882565
    q: 5
    varpi: 64.06585565214368
  limiter:
    mu: 6030.894507442793
    phi_max: 50.0
  velocity: xhat1_dot
metrics:
  mean_abs_error: 0.0006978535175150901
  energy: 117.67441584413261
untuned:
  mean_abs_error: 0.0025000192121938107
  energy: 117.70245092600156
