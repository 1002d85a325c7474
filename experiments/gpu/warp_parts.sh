#!/bin/bash
# MuJoCo Warp for a device call, in parts small enough to carry (run here, at the repository root).
#
# warp-lang's wheel is 150 MB and a call carries 64 MiB with the working tree (~47 MiB), so the
# packages travel as one xz tar split into PART_MB pieces, one piece per call on a warm machine:
# ignored paths a call carried stay in the device's checkout until the machine is given back, so
# the pieces add up there, and run_warp.sh joins them once all are present. Left out of the tar
# (a GPU run needs none of them): warp-clang.so (Warp's CPU compiler, 69 MB; Warp loads it only
# where present), Warp's examples and tests.
#
#   bash experiments/gpu/warp_parts.sh        # writes .warp_parts/warp.tar.xz.part_aa, _ab, …
# then one call per piece, each carrying its file (any other work in the same call is fine):
#   carry [".warp_parts/warp.tar.xz.part_aa"], then [".warp_parts/warp.tar.xz.part_ab"], …
# each within the machine's idle release (status: idle_release_s) of the one before, the last
# running `bash experiments/gpu/run_warp.sh` (which says what is missing if a piece is).
set -euo pipefail
cd "$(dirname "$0")/../.."
PART_MB=${PART_MB:-14}  # what fits beside the tree (47 MiB on 2026-12-25)
WARP_LANG=${WARP_LANG:-warp-lang==1.20.1}
MUJOCO_WARP=${MUJOCO_WARP:-mujoco-warp==4.2.0}  # runs with the device's mujoco 4.1.0 (checked here)
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
python3 -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 --implementation cp \
  --platform manylinux_2_28_x86_64 --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64 \
  -d "$work/wheels" "$WARP_LANG" "$MUJOCO_WARP"
mkdir -p "$work/site"
for wheel in "$work"/wheels/*.whl; do unzip -q -o "$wheel" -d "$work/site"; done
rm -rf "$work"/site/warp/bin/warp-clang.so "$work"/site/warp/examples "$work"/site/warp/tests
rm -rf .warp_parts && mkdir -p .warp_parts
tar -C "$work/site" -cf - . | xz -6 -T2 | split -b "${PART_MB}M" - .warp_parts/warp.tar.xz.part_
(cd .warp_parts && sha256sum warp.tar.xz.part_* > SHA256SUMS)
ls -l .warp_parts
echo "carry .warp_parts/SHA256SUMS with the first piece; run_warp.sh checks every piece against it"
