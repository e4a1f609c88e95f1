#!/usr/bin/env bash
# Short runs of residual SAC (and one TD3) on the `hard` distribution exploring
# the residual scale (5, 1, 0.5 N·m), the reward's error scale (1e-3, 1e-4 rad)
# and the torque weight w_u (0.01, 0.1, 1). Two runs at a time, one torch thread each.
# Usage: bash agents/sweep.sh OUT [NAME ...]   (default: every run below)
set -euo pipefail
OUT=${1:-runs/sweep}
shift || true
PY=${PY:-.venv/bin/python}
SAC=agents/configs/sac_residual_tracking_hard.yml
TD3=agents/configs/td3_residual_tracking_hard.yml
declare -A ARGS=(
  [rs5_e1e-3]="--config $SAC --timesteps 60000 --env-kwargs residual_scale=5"
  [rs1_e1e-3]="--config $SAC --timesteps 60000 --env-kwargs residual_scale=1"
  [rs0.5_e1e-3]="--config $SAC --timesteps 30000 --env-kwargs residual_scale=0.5"
  [rs1_e1e-4]="--config $SAC --timesteps 30000 --env-kwargs residual_scale=1 reward.e_scale=1e-4"
  [rs1_e1e-3_wu0.1]="--config $SAC --timesteps 30000 --env-kwargs residual_scale=1 reward.w_u=0.1"
  [rs5_e1e-3_wu1]="--config $SAC --timesteps 30000 --env-kwargs residual_scale=5 reward.w_u=1.0"
  [rs5_e1e-4]="--config $SAC --timesteps 30000 --env-kwargs residual_scale=5 reward.e_scale=1e-4"
  [td3_rs1_e1e-3]="--config $TD3 --timesteps 30000 --env-kwargs residual_scale=1"
)
ORDER=(rs5_e1e-3 rs1_e1e-3 rs0.5_e1e-3 rs1_e1e-4 rs1_e1e-3_wu0.1 td3_rs1_e1e-3 rs5_e1e-3_wu1 rs5_e1e-4)
NAMES=("${@:-${ORDER[@]}}")
run() {
  mkdir -p "$OUT/$1"
  # shellcheck disable=SC2086
  "$PY" agents/train.py --no-progress --out "$OUT/$1" ${ARGS[$1]} > "$OUT/$1/log.txt" 2>&1
}
for ((k = 0; k < ${#NAMES[@]}; k += 2)); do
  run "${NAMES[k]}" &
  if ((k + 1 < ${#NAMES[@]})); then run "${NAMES[k + 1]}" & fi
  wait
done
