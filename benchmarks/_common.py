"""Shared helpers of the benchmarks: synthetic device chunks, timing, memory, the BROAD
trials, the bandwidth measurement, bytes per sample, and the commit-and-JSON tail every
accuracy benchmark ends with."""

from __future__ import annotations

import glob
import os
import resource
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))


def data_root() -> Path:
    env = os.environ.get("ACS_JAX_DATA")
    if env:
        return Path(env)
    for cand in (REPO / ".." / "shared" / "data", REPO / ".." / ".." / "shared" / "data"):
        if (cand / "broad").exists():
            return cand.resolve()
    return (REPO / ".." / "shared" / "data").resolve()


def broad_files() -> list[str]:
    d = data_root() / "broad"
    return sorted(f for f in glob.glob(str(d / "*")) if f.endswith((".hdf5", ".mat")))


def synthetic_chunk(P: int, R: int, Tc: int, seed: int = 0):
    """Device-resident chunk of plausible IMU samples (R recordings) + the initial grid state."""
    import jax
    import jax.numpy as jnp

    from acs_jax.batch.kernel import init_grid
    from acs_jax.filter import FilterParams, Inputs, Reference

    rng = np.random.default_rng(seed)
    f32 = np.float32
    inp = Inputs(
        gyr=jnp.asarray(rng.normal(0, 0.3, (Tc, R, 3)).astype(f32)),
        acc=jnp.asarray((rng.normal(0, 0.3, (Tc, R, 3)) + [0, 0, 9.81]).astype(f32)),
        mag=jnp.asarray((rng.normal(0, 1, (Tc, R, 3)) + [0, 20, -40]).astype(f32)),
        temp=jnp.full((Tc, R), 25.0, jnp.float32), dt=jnp.full((Tc, R), 1 / 286, jnp.float32),
        valid=jnp.ones((Tc, R), bool))
    ref = Reference(quat=jnp.tile(jnp.asarray([1.0, 0, 0, 0], jnp.float32), (Tc, R, 1)), mask=jnp.ones((Tc, R), bool))
    params = jax.tree.map(lambda a: jnp.broadcast_to(a, (P,)), FilterParams.default())
    return params, init_grid(params, R), inp, ref


def state_bytes_per_pair() -> int:
    import jax

    from acs_jax.filter import FilterParams, init

    s = init(FilterParams.default())
    return int(sum(np.asarray(a).nbytes for a in jax.tree.leaves(s)))


INPUT_BYTES = 3 * 12 + 4 + 4 + 1  # gyr, acc, mag, temp, dt, valid
REF_BYTES = 16 + 1  # reference quaternion + mask


def peak_memory(device) -> dict:
    out = {"host_rss_peak_bytes": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024}
    try:
        st = device.memory_stats() or {}
        if "peak_bytes_in_use" in st:
            out["device_peak_bytes"] = int(st["peak_bytes_in_use"])
    except Exception:  # CPU devices have no memory stats
        pass
    return out


def bandwidth(device, n_bytes: int) -> float:
    """Device memory bandwidth (bytes/s) from ``y = x + 1`` over a large float32 array
    (reads and writes n_bytes each)."""
    import jax
    import jax.numpy as jnp

    n = n_bytes // 4
    x = jax.device_put(jnp.zeros(n, jnp.float32), device)
    f = jax.jit(lambda a: a + 1.0)
    f(x).block_until_ready()
    best = float("inf")
    for _ in range(5):
        t = time.perf_counter()
        f(x).block_until_ready()
        best = min(best, time.perf_counter() - t)
    return 2 * n * 4 / best


def timed(fn, repeat: int = 3) -> float:
    """Best wall time of ``fn()`` (which must block)."""
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def machine() -> str:
    import platform

    cpu = platform.processor() or platform.machine()
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} logical CPUs"


def revision(watch: tuple[str, ...] = ("acs_jax/filter", "configs")) -> str:
    """Short commit of the checkout, with a note when the working tree differs from it under
    ``watch`` (the filter code and defaults a run imports: its figures are then not the
    commit's); ``"unknown"`` outside a git checkout."""
    import subprocess

    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True, text=True,
                             check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", *watch], cwd=REPO, capture_output=True,
                               text=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    n = len(dirty.splitlines())
    return rev + (f" ({n} file(s) under {', '.join(watch)} modified in the working tree)" if n else "")


def write_json(path, obj) -> None:
    """Write ``obj`` as indented JSON to ``path`` atomically (a reader never sees half a
    file; the parent folder is created; numpy scalars are written as floats)."""
    import json

    from acs_jax.atomic import atomic_write

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(path) as f:
        json.dump(obj, f, indent=1, default=float)


def print_table(rows: list[dict], cols: list[str]) -> None:
    w = {c: max(len(c), *(len(_f(r.get(c))) for r in rows)) for c in cols}
    print("  ".join(c.rjust(w[c]) for c in cols))
    for r in rows:
        print("  ".join(_f(r.get(c)).rjust(w[c]) for c in cols))


def _f(v) -> str:
    if isinstance(v, float):
        return f"{v:.3g}"
    return "" if v is None else str(v)
