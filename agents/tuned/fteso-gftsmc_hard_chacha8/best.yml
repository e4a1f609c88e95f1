name: tuned-fteso-gftsmc
baseline: fteso-gftsmc
set: hard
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
    k1: 121.63179784158905
    k2: 5131.924937778516
    k3: 62518.334579119706
  law_params:
    epsilon: 11.535642072800888
    k1:
    - 63.05151279115567
    - 231.80583004964737
    k2:
    - 20.857323157514355
    - 81.29467501832787
    p: 7
    psi: 7.072077150316846
    q: 5
    varpi: 70.86172157302686
  limiter:
    mu: 12424.814080744143
    phi_max: 50.0
  velocity: xhat1_dot
metrics:
  mean_abs_error: 0.0006841644463490776
  energy: 115.71915042959974
untuned:
  mean_abs_error: 0.0024384818255127946
  energy: 117.85684497121493
