"""The CPU kernel pin: the same detector bits on every x86-64 machine."""

import os
import platform
import subprocess
import sys

import pytest

from tiebot.nets import cpu_kernels
from tiebot.nets.cpu_kernels import PINNED, pin_cpu_kernels


def test_the_pin_sets_what_the_environment_leaves_unset(monkeypatch):
    monkeypatch.setattr(cpu_kernels.platform, "machine", lambda: "x86_64")
    for k in PINNED:
        monkeypatch.delenv(k, raising=False)
    monkeypatch.setenv("MKL_CBWR", "COMPATIBLE")  # a user's own choice stays
    assert pin_cpu_kernels() == {"ONEDNN_MAX_CPU_ISA": "AVX2", "ATEN_CPU_CAPABILITY": "avx2"}
    assert os.environ["MKL_CBWR"] == "COMPATIBLE" and os.environ["ONEDNN_MAX_CPU_ISA"] == "AVX2"
    assert pin_cpu_kernels() == {}


def test_other_architectures_are_left_alone(monkeypatch):
    monkeypatch.setattr(cpu_kernels.platform, "machine", lambda: "aarch64")
    for k in PINNED:
        monkeypatch.delenv(k, raising=False)
    assert pin_cpu_kernels() == {} and not any(k in os.environ for k in PINNED)


@pytest.mark.skipif(platform.machine().lower() not in ("x86_64", "amd64"), reason="x86-64 only")
def test_importing_tiebot_runs_torch_on_its_avx2_kernels():
    """In a fresh process without the variables: ``import tiebot`` before torch's first
    operation is enough (torch reads them then, not at its import)."""
    env = {k: v for k, v in os.environ.items() if k not in PINNED}
    code = "import torch, tiebot; torch.ones(2).sum(); print(torch.backends.cpu.get_cpu_capability())"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.split()[-1] in ("AVX2", "DEFAULT")  # DEFAULT: a processor without AVX2
