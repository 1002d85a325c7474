"""What the tests share (importable as `support`: pyproject's pytest `pythonpath`): the toy envs,
the subprocess runner, the small settings and MuJoCo's C engine as the leg's reference."""

from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
REFERENCE_AGENTS = REPO / "experiments" / "reference_agents"  # the reference's own leg agents
