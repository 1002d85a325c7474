#!/bin/bash
# One device call that does E2's TDPO runs and then the kernel campaign in what is left, packed
# into $OUT/results.tgz (a call brings back at most 8 files; compare writes one per seed).
#   E2_STAGES (default e2_leg_simplified+tdpo; e2_leg+tdpo ran on 2026-12-24), E2_STEPS
#   (default 5e8), E2_LIMIT (s, default 330), CALL_LIMIT (s, default 570): the whole call, the
#   campaign getting what E2 leaves.
OUT=${OUT:-gpu_results}
timeout "${E2_LIMIT:-330}" env E2_STEPS="${E2_STEPS:-500000000}" \
  bash "$(dirname "$0")/run_e2.sh" ${E2_STAGES:-e2_leg_simplified+tdpo}
left=$(( ${CALL_LIMIT:-570} - SECONDS - 15 ))
[ "$left" -gt 60 ] && CAMPAIGN_DEADLINE=$left bash "$(dirname "$0")/run_kernel.sh"
tar czf /tmp/results.tgz -C "$OUT" . && find "$OUT" -mindepth 1 -delete && mv /tmp/results.tgz "$OUT/"
