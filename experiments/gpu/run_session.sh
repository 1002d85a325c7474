#!/bin/bash
# One device call: the kernel campaign (run_kernel.sh) and E2's runs, packed into
# $OUT/results.tgz (a call brings back at most 8 files; compare writes one per seed).
#   E2_STAGES (default e2_leg_simplified+tdpo; e2_leg+tdpo ran on 2026-12-24), E2_STEPS
#   (default 5e8), E2_LIMIT (s, default 330), CALL_LIMIT (s, default 570): the whole call.
#   KERNEL_FIRST=N: the campaign first, for at most N s (its UNROLLED_ONLY etc. apply), then E2
#   in what is left; by default E2 first and the campaign gets what E2 leaves.
OUT=${OUT:-gpu_results}
here=$(dirname "$0")
if [ -n "${KERNEL_FIRST:-}" ]; then
  CAMPAIGN_DEADLINE=$KERNEL_FIRST bash "$here/run_kernel.sh"
  e2_limit=$(( ${CALL_LIMIT:-570} - SECONDS - 15 ))
  timeout "$e2_limit" env E2_STEPS="${E2_STEPS:-500000000}" \
    bash "$here/run_e2.sh" ${E2_STAGES:-e2_leg_simplified+tdpo}
else
  timeout "${E2_LIMIT:-330}" env E2_STEPS="${E2_STEPS:-500000000}" \
    bash "$here/run_e2.sh" ${E2_STAGES:-e2_leg_simplified+tdpo}
  left=$(( ${CALL_LIMIT:-570} - SECONDS - 15 ))
  [ "$left" -gt 60 ] && CAMPAIGN_DEADLINE=$left bash "$here/run_kernel.sh"
fi
tar czf /tmp/results.tgz -C "$OUT" . && find "$OUT" -mindepth 1 -delete && mv /tmp/results.tgz "$OUT/"
