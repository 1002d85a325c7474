#!/bin/bash
# The reference's whole leg run (19,840 iterations, 4·10¹⁰ counted steps) with the default scan
# rollouts and the accelerator's default Newton loop (scan3; the kernel measured slower on a GPU,
# BENCHMARKS.md), continued across device calls.
# The run directory lives in .runs/leg_headline (git-ignored:
# `echo /.runs/ >> .git/info/exclude`); carry .whl and .runs, and after each call unpack the
# returned archive over .runs here:  tar xzf <files_at>/leg_headline.tgz
# A call trains for HEADLINE_SECONDS (default 500), then SIGTERM checkpoints the run (exit 143)
# and the archive goes back; the next call resumes from the latest checkpoint, bit-identically.
source "$(dirname "$0")/prelude.sh"
RUN=.runs/leg_headline
SECONDS_FOR_TRAINING=${HEADLINE_SECONDS:-500}
SEEDS_NOTE="seed 0"
if [ -f "$RUN/config.json" ]; then
  CMD=(python3 -m tdpo_jax.train --resume "$RUN" --iterations 19840 --log none)
else
  mkdir -p .runs
  CMD=(python3 -m tdpo_jax.train --env leg --iterations 19840 --seed 0
       --run-dir "$RUN" --checkpoint-every-s 120 --log none)
fi
echo "${CMD[@]}" | tee "$OUT/headline_command.txt"
timeout -s TERM "$SECONDS_FOR_TRAINING" "${CMD[@]}" 2>&1 | quiet | tail -n 200 > "$OUT/headline.log"
echo "exit ${PIPESTATUS[0]} ($SEEDS_NOTE)" | tee -a "$OUT/headline.log"
tar czf "$OUT/leg_headline.tgz" .runs/leg_headline
ls -la "$OUT"
