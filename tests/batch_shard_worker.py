"""Run in a subprocess with 2 simulated CPU devices (see test_batch_shard.py): the same
batched computations as the unsharded tests, sharded over a mesh of both devices, along
the parameter sets (P = 2: one per device) and along the recordings (R = 3, padded to 4)."""

from __future__ import annotations

import sys

import jax
import numpy as np

from acs_jax.batch import batch_mesh, make_batch, run_grid
from acs_jax.batch.sweep import grid_params
from acs_jax.filter import FilterParams
from batch_synth import synth
from test_batch_runs import CHUNK, CONFIG, LENGTHS, SWEEP_VALUES


def main(out: str) -> None:
    assert jax.device_count() == 2, jax.devices()
    mesh = batch_mesh()
    recs = [synth(n, seed) for seed, n in enumerate(LENGTHS)]
    batch = make_batch(recs)
    p = FilterParams.default()
    grid, _ = grid_params(p, {"acc_noise": np.asarray(SWEEP_VALUES)})
    res = {}
    for axis in sys.argv[2].split(","):
        g = run_grid(grid, CONFIG, batch, chunk=CHUNK, mesh=mesh, shard_axis=axis, progress=False)
        res[f"sq_{axis}"], res[f"n_{axis}"] = g.sq, g.n
    np.savez(out, **res)


if __name__ == "__main__":
    main(sys.argv[1])
