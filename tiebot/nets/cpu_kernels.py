"""The same CPU kernels on every x86-64 machine, so that training gives the same bits.

PyTorch's CPU build picks its kernels by the processor it runs on: oneDNN (convolutions) by
its instruction set, MKL (matrix products) by its instruction set and vendor, ATen's own by its
instruction set. Each picks a different order of floating-point additions, so the detector
trained on one machine differs from the one trained on another with the same seed. Measured
2026-12-20: a `dvc repro` of `keypoints` on an AMD EPYC with AVX-512 gave a different
`initial.pt` from the one committed the day before (mean keypoint error on the knot 0.0935 m
against 0.0713 m), while the simulator's outputs (`data/demo`) were bit-identical; five
training steps of the PointNet++ there gave other weights with oneDNN capped at AVX2 than
uncapped, and (oneDNN off) with MKL's own choice than with MKL pinned to AVX2 or AVX-512, while
ATen's AVX2 and AVX-512 kernels agreed. With the pin that box wrote the committed
`initial.pt` to the bit (docs/keypoints.md): the earlier boxes had trained on AVX2 kernels.

:func:`pin_cpu_kernels` caps all three at AVX2 (every x86-64 processor since 2013-2015 has it)
before the first tensor operation. A variable already set in the environment is left as it is,
so ``ONEDNN_MAX_CPU_ISA=ALL`` (or another value) restores the native kernels. What it cannot
pin: the number of threads (a reduction split over more threads adds in another order; the
default profile is measured on 2 cores), other architectures (aarch64 has none of these
variables), and the GPU.
"""

from __future__ import annotations

import os
import platform

#: environment variable -> value; read by each library at its first operation, not at import.
PINNED = {"ONEDNN_MAX_CPU_ISA": "AVX2", "MKL_CBWR": "AVX2", "ATEN_CPU_CAPABILITY": "avx2"}


def pin_cpu_kernels() -> dict[str, str]:
    """Cap oneDNN, MKL and ATen at their AVX2 kernels on x86-64 unless the environment says
    otherwise. Returns the variables it set (none elsewhere, or when all were set already)."""
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return {}
    set_now = {k: v for k, v in PINNED.items() if k not in os.environ}
    os.environ.update(set_now)
    return set_now
