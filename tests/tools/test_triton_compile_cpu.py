"""experiments/triton_compile_cpu.py and what it found: the rollout kernel's memory ops.

Triton's coalescing pass walks the whole kernel once per load or store; with a load per state row
and a store per output row (137 loads, 64 stores for the leg) it took ~95 % of the kernel's Triton
compile (the script, standalone Triton for sm_90 on a CPU). The kernel now loads each input block
once and stores its outputs once. Only the lowering runs here (JAX lowers for CUDA on a CPU); the
Triton compile itself needs the `triton` package, which the project does not depend on.
"""

from __future__ import annotations

import sys

import pytest
from support.scripts import load_experiment


@pytest.fixture(scope="module")
def script():
    return load_experiment("triton_compile_cpu.py")


@pytest.mark.parametrize("env_name", ["leg", "pendulum"])
def test_kernel_loads_each_input_block_once_and_stores_once(script, env_name):
    [module] = script.triton_modules(env_name, warps=1, horizon=16, lanes=4)
    ops = script.memory_ops(module)
    # one store of the packed outputs (its swap reads the old block once: one of the loads)
    assert ops["store"] == 1
    # before the packing the leg had 137 loads and the pendulum 26; now: 6 input blocks, the
    # swap's read, the policy's weight rows and matrices (11) and the leg's two noise-table reads
    assert ops["load"] <= {"leg": 20, "pendulum": 18}[env_name], ops


def test_memory_ops_counts_loads_and_stores(script):
    text = "%1 = tt.load %0 : t\n%2 = tt.load %1 : t\ntt.store %0, %2 : t\n"
    assert script.memory_ops(text) == {"load": 2, "store": 1}


def test_refuses_a_missing_triton_site(script, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(sys, "argv", ["triton_compile_cpu.py", "--triton-site", str(tmp_path)])
    with pytest.raises(SystemExit):
        script.main()
    assert "--triton-site must be a folder holding the triton package" in capsys.readouterr().err
