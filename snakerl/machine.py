"""What a result depends on besides the code, the config and the seed: the CPU's vector units and the packages.

Trajectories are chaotic, so one differing last bit grows into another trajectory within an episode, and the
last bits depend on the CPU: MKL's small products (the CPG's 4x4 coupling product gave other bits on one
machine's CPU than on another's, ``experiments/step_breakdown.py``) and the kernels torch picks at run time
(AVX2, AVX-512). The same command reproduces a ``metrics.json`` byte for byte on machines with the same
fingerprint and gives other draws of the same quantities elsewhere (docs/research_log.md, "Reproducing a number on another
machine"). Every ``run.json``, ``metrics.json`` and bench result records it.
"""

from __future__ import annotations

import platform
from functools import cache
from importlib import metadata

PACKAGES = ("torch", "numpy", "mujoco", "torchrl", "tensordict")


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _numpy_simd() -> list[str]:
    """The SIMD targets numpy dispatches to on this CPU (what ``numpy.show_runtime`` lists as found)."""
    try:  # numpy's private module: a numpy that moves it gives an empty list, not an error
        from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__
    except ImportError:
        return []
    return [name for name in __cpu_dispatch__ if __cpu_features__.get(name)]


@cache
def fingerprint() -> dict:
    import torch

    return {"cpu": _cpu_model(), "torch_cpu_capability": torch.backends.cpu.get_cpu_capability(),
            "numpy_simd": _numpy_simd(), "packages": {name: metadata.version(name) for name in PACKAGES}}
