"""Which machine and libraries made a result: written into every result file.

Floating-point results are bit-exact on one machine only: numpy, torch and PyBullet pick
other vector kernels on a CPU without AVX-512 (docs/REPRODUCIBILITY.md). A result file
therefore names the CPU, its vector extensions and the versions that computed it, so a
reader knows whether a rerun elsewhere can match it bit for bit or only in distribution.
"""

from __future__ import annotations

import os
import platform
import sys
from importlib import metadata
from typing import Any

PACKAGES = ("numpy", "torch", "pybullet", "pymavlink", "gymnasium")
VECTOR_FLAGS = ("avx", "avx2", "fma", "avx512f", "avx512bw", "avx512vl", "avx512_vnni")
KERNEL_SETTINGS = ("NPY_DISABLE_CPU_FEATURES", "ATEN_CPU_CAPABILITY", "OPENBLAS_CORETYPE")


def _cpu() -> tuple[str, list[str]]:
    """The CPU's model name and which of ``VECTOR_FLAGS`` it has (Linux; else platform's)."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            text = f.read()
    except OSError:
        return platform.processor() or platform.machine(), []
    model, flags = platform.machine(), set()
    for line in text.splitlines():
        key, _, value = line.partition(":")
        key = key.strip()
        if key == "model name" and model == platform.machine():
            model = value.strip()
        elif key == "flags" and not flags:
            flags = set(value.split())
    return model, [f for f in VECTOR_FLAGS if f in flags]


def machine_info() -> dict[str, Any]:
    """CPU, vector extensions, cores, OS, Python and the numeric libraries' versions."""
    model, flags = _cpu()
    versions = {}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return {
        "cpu": model,
        "vector_extensions": flags,
        "avx512": any(f.startswith("avx512") for f in flags),
        "cores": os.cpu_count(),
        "machine": platform.machine(),
        "os": f"{platform.system()} {platform.release()}",
        "python": sys.version.split()[0],
        "packages": versions,
        "kernel_settings": {k: os.environ[k] for k in KERNEL_SETTINGS if k in os.environ},
    }


def cpu_kind(info: dict[str, Any] | None) -> str:
    """``AVX-512`` or ``no AVX-512`` for a `machine_info` dict (``?`` when not recorded):
    the two kinds of x86-64 CPU between which floats stop being bit-exact."""
    avx512 = (info or {}).get("avx512")
    return "?" if avx512 is None else ("AVX-512" if avx512 else "no AVX-512")
