#!/usr/bin/env bash
# The comparison runs behind experiments/results/compare/ (README "Baselines"), in priority order,
# one after the other (2-core CPU). Each line is one `python -m tdpo_jax.compare` call; JSON per
# method and seed is written as each method finishes. Usage: bash experiments/run_comparisons.sh [STAGE...]
set -uo pipefail
cd "$(dirname "$0")/.."
PY=.venv/bin/python
OUT=experiments/results/compare
run() { local name=$1; shift; echo "=== $name: $*"; $PY -m tdpo_jax.compare --out "$OUT/$name" "$@"; }
common="--seeds 8 --num-evals 10 --episodes 64"
stage() {
  case $1 in
    e1_v1_long) run e1_v1_long --env pendulum_nlr_v1 --methods tdpo $common --env-steps 20000000 --num-evals 20 ;;
    e1_v1) run e1_v1 --env pendulum_nlr_v1 --methods tdpo,ppo,td3,trpo $common --env-steps 300000 --option td3.num_envs=16 ;;
    e6_[0-9]*) run "$1" --env "pendulum_nonlocal_${1#e6_}" --methods tdpo,ppo,td3,trpo $common --env-steps 300000 --option td3.num_envs=16 ;;
    e6_none) run e6_none --env pendulum --methods tdpo,ppo,td3,trpo $common --env-steps 300000 --option td3.num_envs=16 ;;
    e5_*) run "$1" --env "pendulum_delay_${1#e5_}" --methods tdpo,ppo,td3,trpo $common --env-steps 300000 --option td3.num_envs=16 ;;
    e1_v*_long) run "$1" --env "pendulum_nlr_${1#e1_}" --methods tdpo $common --env-steps 20000000 --num-evals 10 ;;
  esac
}
stages=${*:-e1_v1_long e1_v1 e6_none e6_20 e6_2 e6_200 e5_1 e5_3 e5_5}
for s in $stages; do stage "$s"; done
echo "=== all done"
