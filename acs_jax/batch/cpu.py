"""XLA settings for batched runs on a CPU (call before JAX starts its backend).

Two measured levers (``benchmarks/throughput.py``, 2-core x86-64, ``benchmarks/RESULTS.md``):

* ``--xla_cpu_use_fusion_emitters=false``: XLA's older loop emitters compile the filter's
  step (≈ 50 elementwise fusions per time step) into faster code than the newer fusion
  emitters — 1.3–1.9× the samples/s of the batched kernel on jax 0.10. The flag only selects
  a code generator; the maths and the results (to float32 rounding) are the same.
* ``--xla_force_host_platform_device_count=N``: N XLA CPU devices, one thread each, so the
  batch axis can be sharded over N cores (:mod:`acs_jax.batch.shard`); XLA's CPU backend
  runs one while-loop on one thread otherwise.

XLA aborts on flags it does not know, so the emitter flag is only added for the jax
versions it was measured on (0.4.36 – 0.11.x).
"""

from __future__ import annotations

import os
import warnings

__all__ = ["cpu_batch_flags", "apply_cpu_batch_flags"]

_EMITTERS = "--xla_cpu_use_fusion_emitters=false"
_TESTED = ((0, 4, 36), (0, 12, 0))  # [lo, hi)


def _jax_version() -> tuple[int, ...]:
    from importlib.metadata import version

    out = []
    for part in version("jax").split(".")[:3]:
        digits = "".join(ch for ch in part if ch.isdigit())
        out.append(int(digits or 0))
    return tuple(out)


def cpu_batch_flags(devices: int | None = None) -> list[str]:
    """The XLA flags :func:`apply_cpu_batch_flags` would add (none already present)."""
    have = os.environ.get("XLA_FLAGS", "")
    flags = []
    lo, hi = _TESTED
    if "xla_cpu_use_fusion_emitters" not in have and lo <= _jax_version() < hi:
        flags.append(_EMITTERS)
    if devices and devices > 1 and "xla_force_host_platform_device_count" not in have:
        flags.append(f"--xla_force_host_platform_device_count={int(devices)}")
    return flags


def apply_cpu_batch_flags(devices: int | None = None) -> list[str]:
    """Append the CPU batch flags to ``XLA_FLAGS``; returns what was added.

    Must run before JAX initialises its backends (before the first array is made); if it
    is too late, nothing is changed and a warning says so.
    """
    import jax._src.xla_bridge as xb

    flags = cpu_batch_flags(devices)
    if not flags:
        return []
    if xb.backends_are_initialized():
        warnings.warn("acs_jax.batch.cpu: JAX is already running; XLA flags not applied", stacklevel=2)
        return []
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " " + " ".join(flags)).strip()
    return flags
