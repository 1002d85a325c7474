"""experiments/leg_learning_curve.py: leg runs' payoffs beside the reference run."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).parents[2] / "experiments" / "leg_learning_curve.py"


def run_dir(path: Path, payoffs: list[float]) -> Path:
    path.mkdir()
    rows = [
        {"iteration": i + 1, "counted_steps": (i + 1) * 2_016_000, "normalized_payoff": p}
        for i, p in enumerate(payoffs)
    ]
    (path / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    return path


def draw(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True)


def test_two_runs_are_drawn_and_summarised(tmp_path):
    first = run_dir(tmp_path / "a", [-76.9, -70.0, -60.0])
    second = run_dir(tmp_path / "b", [-76.9, -75.0])
    out = tmp_path / "curve.png"
    done = draw(str(first), str(second), "--labels", "kernel", "scan", "--out", str(out))
    assert done.returncode == 0, done.stderr
    assert out.stat().st_size > 10_000
    lines = done.stdout.splitlines()
    assert lines[0].startswith(
        "kernel: 3 iterations, 6.05e+06 counted steps: payoff -76.90 → -60.00"
    )
    assert lines[1].startswith("scan: 2 iterations") and "best -75.00" in lines[1]


def test_labels_must_match_the_runs(tmp_path):
    first = run_dir(tmp_path / "a", [-76.9])
    done = draw(str(first), "--labels", "one", "two", "--out", str(tmp_path / "x.png"))
    assert done.returncode == 2
    assert "--labels names 2 runs, but 1 were given" in done.stderr
