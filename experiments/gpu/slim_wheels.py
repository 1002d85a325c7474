"""Drop MJX's test data from the downloaded mujoco_mjx wheel, so the tree and .whl fit in one call.

A device call carries at most 64 MiB (the working tree with what it names); the mujoco_mjx wheel is
7.4 MiB, almost all of it `mujoco/mjx/test_data/` (meshes of MJX's own test models), which nothing
here loads: the leg's MJX oracle builds its model from envs/leg, Brax its envs from Brax's assets.
Rewrites the wheel in place without those files and without their RECORD lines (pip checks the
files it installs against RECORD), and says what it saved. Run after the `pip download` of
experiments/gpu/run_bench.sh's header:  python3 experiments/gpu/slim_wheels.py .whl
"""

from __future__ import annotations

import sys
import zipfile
from pathlib import Path

DROPPED = "mujoco/mjx/test_data/"


def slim(wheel: Path) -> int:
    """Rewrite `wheel` without DROPPED; returns the bytes saved (0 where there was nothing)."""
    with zipfile.ZipFile(wheel) as source:
        entries = source.infolist()
        if not any(entry.filename.startswith(DROPPED) for entry in entries):
            return 0
        before = wheel.stat().st_size
        slimmed = wheel.with_suffix(".slim")
        with zipfile.ZipFile(slimmed, "w", zipfile.ZIP_DEFLATED) as target:
            for entry in entries:
                if entry.filename.startswith(DROPPED):
                    continue
                data = source.read(entry)
                if entry.filename.endswith(".dist-info/RECORD"):
                    lines = data.decode().splitlines(keepends=True)
                    data = "".join(line for line in lines if not line.startswith(DROPPED)).encode()
                target.writestr(entry, data)
    slimmed.replace(wheel)
    return before - wheel.stat().st_size


def main() -> None:
    if len(sys.argv) != 2 or not Path(sys.argv[1]).is_dir():
        sys.exit("usage: python3 experiments/gpu/slim_wheels.py WHEEL_FOLDER (e.g. .whl)")
    for wheel in sorted(Path(sys.argv[1]).glob("mujoco_mjx-*.whl")):
        saved = slim(wheel)
        print(f"{wheel.name}: {saved / 2**20:.1f} MiB of {DROPPED} dropped" if saved else
              f"{wheel.name}: nothing to drop")  # fmt: skip


if __name__ == "__main__":
    main()
