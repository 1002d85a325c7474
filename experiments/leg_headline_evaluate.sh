#!/bin/bash
# Issue 16 item 4's last step, on any machine (a CPU takes about a minute): the headline run's
# policy and the reference's final agent evaluated on the same 64 fixed initial states
# (`python -m tdpo_jax.evaluate`, seed 0), and the run's policy rendered in the 0.7 m drop
# (`python -m tdpo_jax.render`, the strip at the README's times and a half-speed GIF).
# The run directory defaults to .runs/leg_headline (unpack experiments/results/leg_headline/run.tgz
# there first); its policy.npz once the run has completed, else policy_interrupted.npz, the policy
# of the last completed iteration. Results go to experiments/results/leg_headline/.
set -euo pipefail
RUN=${1:-.runs/leg_headline}
DEST=experiments/results/leg_headline
PY=${PYTHON:-.venv/bin/python}
REFERENCE=experiments/reference_agents/leg_4khz_step39997440000.npz
if [ -f "$RUN/policy.npz" ]; then POLICY=$RUN/policy.npz; else POLICY=$RUN/policy_interrupted.npz; fi
[ -f "$POLICY" ] || { echo "no policy in $RUN (policy.npz or policy_interrupted.npz)" >&2; exit 1; }
ITERATION=$(tail -n 1 "$RUN/metrics.jsonl" | "$PY" -c "import json, sys; print(json.load(sys.stdin)['iteration'])")
echo "the run's policy: $POLICY (iteration $ITERATION)"
"$PY" -m tdpo_jax.evaluate --env leg --policy "$POLICY" --episodes 64 --seed 0 \
  --json "$DEST/evaluate_headline.json" --plot "$DEST/evaluate_headline.png" > /dev/null
"$PY" -m tdpo_jax.evaluate --env leg --policy "$REFERENCE" --episodes 64 --seed 0 \
  --json "$DEST/evaluate_reference_final.json" > /dev/null
"$PY" -m tdpo_jax.render --env leg --policy "$POLICY" --out "$DEST/drop_headline.gif" --slowdown 2 \
  --width 320 --height 320 --strip "$DEST/drop_headline_strip.png" \
  --strip-times 0 0.2 0.3 0.34 0.38 0.45 0.6 2.0 > /dev/null
"$PY" - "$DEST" "$ITERATION" <<'EOF'
import json, sys
from pathlib import Path
dest, iteration = Path(sys.argv[1]), int(sys.argv[2])
rows = {"headline run, iteration %d" % iteration: dest / "evaluate_headline.json",
        "reference, final agent": dest / "evaluate_reference_final.json"}
for name, path in rows.items():
    r = json.loads(path.read_text())
    print(f"{name:32s} payoff {r['normalized_discounted_payoff']:8.3f} ± "
          f"{r['normalized_discounted_payoff_std']:.3f} (median "
          f"{r['normalized_discounted_payoff_median']:.2f}, min {r['normalized_discounted_payoff_min']:.2f}, "
          f"max {r['normalized_discounted_payoff_max']:.2f}) over {r['episodes']} states")
EOF
