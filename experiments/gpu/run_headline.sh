#!/bin/bash
# The reference's whole leg run (19,840 iterations, 4·10¹⁰ counted steps), continued across device
# calls. On a GPU the default rollout ("auto") runs the leg in the rollout kernel, one lane a
# program: 0.156 s an iteration on an H100 against the scan's ~0.9 (BENCHMARKS.md).
# The run directory lives in .runs/leg_headline (git-ignored).
# The run so far is committed as experiments/results/leg_headline/run.tgz: a call that finds no
# run in .runs starts from it, so the first call of a session carries .whl alone; later calls on
# the same warm machine find .runs there. After each call, here:
#   tar xzf <files_at>/leg_headline.tgz && cp <files_at>/leg_headline.tgz \
#     experiments/results/leg_headline/run.tgz   (and commit it, with the call's headline.log)
# A call trains for HEADLINE_SECONDS (default 500), then SIGTERM checkpoints the run (exit 124
# from timeout) and the archive goes back; the next call resumes from the latest checkpoint,
# bit-identically. A run compiles one program for every chunk size (until 2026-12-25 one per
# size: --chunk 64 kept it to one), and the compilation cache travels in .runs/jax_cache, so a
# call on the card of the call before skips the compile.
source "$(dirname "$0")/prelude.sh"
RUN=.runs/leg_headline  # HEADLINE_ARGS: more train options for a new run
SAVED=experiments/results/leg_headline/run.tgz
SECONDS_FOR_TRAINING=${HEADLINE_SECONDS:-500}
use_carried_cache
if [ ! -f "$RUN/config.json" ] && [ -f "$SAVED" ]; then
  tar xzf "$SAVED" && echo "continuing the committed run ($SAVED)"
fi
if [ -f "$RUN/config.json" ]; then
  CMD=(python3 -m tdpo_jax.train --resume "$RUN" --iterations 19840 --log none --chunk 64)
else
  mkdir -p .runs
  CMD=(python3 -m tdpo_jax.train --env leg --iterations 19840 --seed 0 --chunk 64
       --run-dir "$RUN" --checkpoint-every-s 120 --log none ${HEADLINE_ARGS:-})
fi
echo "${CMD[@]}" | tee "$OUT/headline_command.txt"
timeout -s TERM "$SECONDS_FOR_TRAINING" "${CMD[@]}" 2>&1 | quiet | tail -n 200 > "$OUT/headline.log"
echo "exit ${PIPESTATUS[0]} (seed 0)" | tee -a "$OUT/headline.log"
tar czf "$OUT/leg_headline.tgz" "$RUN"
return_carried_cache | tee -a "$OUT/headline.log"
ls -la "$OUT"
