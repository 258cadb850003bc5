"""The kind of CPU the tests run on, as far as torch's float32 rounding depends on it."""

from __future__ import annotations

from pathlib import Path

import torch as th


def cpu_vendor() -> str:
    """The CPU's vendor string (``GenuineIntel``, ``AuthenticAMD``, ...) from ``/proc/cpuinfo``; ``unknown`` elsewhere."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("vendor_id"):
                return line.split(":", 1)[1].strip() or "unknown"
    except OSError:
        pass
    return "unknown"


def cpu_kind() -> str:
    """
    ``<vendor>_<capability>``, e.g. ``GenuineIntel_AVX512``, ``AuthenticAMD_AVX2``: torch's CPU capability
    (``torch.backends.cpu.get_cpu_capability()``) alone does not fix the rounding. Measured: an AMD EPYC
    with AVX-512 rounds as one with AVX2, not as an Intel CPU with AVX-512 (the likely cause: MKL picks
    its matmul kernels by vendor too).
    """
    return f"{cpu_vendor()}_{th.backends.cpu.get_cpu_capability()}"
