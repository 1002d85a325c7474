#!/bin/bash
# How far apart seeds land on the leg (issue 16 item 4: the headline run, seed 0, is behind the
# reference at 2 G counted steps, and the same seed's earlier run was ahead of it): seeds 1-3 of
# the reference configuration, one train run each, to SPREAD_ITERATIONS (default 1280 = 20 chunks
# of 64, 2.58·10⁹ counted steps, past both the reference's jump at ~2 G and seed 0's at 2.5-3.6 G).
# ~0.15 s an iteration with the rollout kernel on an H100 or H200, so ~200 s a seed.
# Runs live in .runs/leg_seed<k> (git-ignored) and are committed as
# experiments/results/leg_seed_spread/runs.tgz; a call that finds none in .runs starts from it.
# Each call trains for SPREAD_SECONDS (default 540) in all: seeds in order, a complete one skipped,
# the one the deadline cuts checkpointed by SIGTERM and resumed bit-identically by the next call.
# After a call, here:
#   tar xzf <files_at>/leg_seed_spread.tgz && cp <files_at>/leg_seed_spread.tgz \
#     experiments/results/leg_seed_spread/runs.tgz
# The chunk of 64 is the headline run's (run_headline.sh), and the seed is an input of the
# program, not part of it, so the seeds share one compile through the cache in .runs/jax_cache.
# (On 2026-12-25 seed 1 compiled anew, 101 s on an H200: the headline run's cached program was
# compiled by resumed calls, whose state orbax gave committed to the device, another program
# than a new run's; restored states are placed as fresh ones since, tests/cli/test_cli.py.)
# SPREAD_SEEDS (default "1 2 3") and SPREAD_ARGS (more train options for new runs) for other
# spreads; a CPU check: SPREAD_ITERATIONS=2 SPREAD_ARGS="--num-pairs 4 --horizon 200".
source "$(dirname "$0")/prelude.sh"
SAVED=experiments/results/leg_seed_spread/runs.tgz
ITERATIONS=${SPREAD_ITERATIONS:-1280}
DEADLINE=$((SECONDS + ${SPREAD_SECONDS:-540}))
use_carried_cache
if ! ls -d .runs/leg_seed* > /dev/null 2>&1 && [ -f "$SAVED" ]; then
  tar xzf "$SAVED" && echo "continuing the committed runs ($SAVED)"
fi
mkdir -p .runs
: > "$OUT/spread.log"
for seed in ${SPREAD_SEEDS:-1 2 3}; do
  run=.runs/leg_seed$seed
  if [ -f "$run/policy.npz" ]; then echo "seed $seed: complete" | tee -a "$OUT/spread.log"; continue; fi
  left=$((DEADLINE - SECONDS))
  [ "$left" -gt 30 ] || { echo "seed $seed: no time left this call" | tee -a "$OUT/spread.log"; break; }
  if [ -f "$run/config.json" ]; then
    cmd=(python3 -m tdpo_jax.train --resume "$run" --iterations "$ITERATIONS" --log none --chunk 64)
  else
    cmd=(python3 -m tdpo_jax.train --env leg --iterations "$ITERATIONS" --seed "$seed" --chunk 64
         --run-dir "$run" --checkpoint-every-s 120 --log none ${SPREAD_ARGS:-})
  fi
  echo "seed $seed (${left} s left): ${cmd[*]}" | tee -a "$OUT/spread.log"
  timeout -s TERM "$left" "${cmd[@]}" 2>&1 | quiet | tail -n 40 >> "$OUT/spread.log"
  echo "exit ${PIPESTATUS[0]} (seed $seed)" | tee -a "$OUT/spread.log"
done
tar czf "$OUT/leg_seed_spread.tgz" .runs/leg_seed*
return_carried_cache | tee -a "$OUT/spread.log"
ls -la "$OUT"
