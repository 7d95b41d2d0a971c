"""Sharded over 2 simulated CPU devices = unsharded (one device), in both layouts: the
sweep's (parameter sets over the devices, recordings replicated) and the recordings axis
over the devices (R = 3 padded to 4 with a repeated recording whose results are dropped).
"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np

from acs_jax.batch import make_batch, run_grid
from acs_jax.batch.sweep import grid_params
from acs_jax.filter import FilterParams
from batch_synth import synth
from conftest import REPO
from test_batch_runs import CHUNK, CONFIG, LENGTHS, SWEEP_VALUES


def test_sharded_equals_unsharded(tmp_path):
    out = tmp_path / "sharded.npz"
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2", JAX_PLATFORMS="cpu",
               PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen([sys.executable, str(REPO / "tests" / "batch_shard_worker.py"), str(out), "params,recordings"], cwd=REPO, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    # meanwhile, the unsharded results in this process (the same compiled shapes as test_batch_runs)
    recs = [synth(n, seed) for seed, n in enumerate(LENGTHS)]
    batch = make_batch(recs)
    p = FilterParams.default()
    grid, _ = grid_params(p, {"acc_noise": np.asarray(SWEEP_VALUES)})
    g = run_grid(grid, CONFIG, batch, chunk=CHUNK, progress=False)
    stdout, stderr = proc.communicate(timeout=900)
    assert proc.returncode == 0, stderr[-3000:]
    sh = np.load(out)
    for axis in ("params", "recordings"):
        assert sh[f"sq_{axis}"].shape == g.sq.shape
        np.testing.assert_array_equal(sh[f"n_{axis}"], g.n)
        # same maths per pair; shapes per device differ (1 set vs 2), so XLA may vectorise
        # differently: equal to float32 rounding (in practice ~1e-7 relative), not always bitwise
        np.testing.assert_allclose(sh[f"sq_{axis}"], g.sq, rtol=1e-5, atol=0)
    assert g.sq.min() > 0
