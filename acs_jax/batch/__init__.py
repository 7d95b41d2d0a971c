"""Batched runs at scale: many recordings × many parameter sets, streamed in time,
reduced on the fly, sharded over devices (see the modules' docstrings).

* :mod:`acs_jax.batch.data` — :class:`Batch`, THE padded batch (time-major host arrays, masks,
  reference, length :func:`buckets`)
* :mod:`acs_jax.batch.kernel` — the jitted chunk kernels: ``vmap`` of the one scan driver
  (:func:`acs_jax.filter.scan.scan`) with the metric / quaternion reducers
* :mod:`acs_jax.batch.stream` — :func:`run_grid`, :func:`run_quats` (chunked drivers)
* :mod:`acs_jax.batch.sweep` — parameter grids and sweeps returning the BROAD metric
* :mod:`acs_jax.batch.shard` — meshes, device placement, ``jax.distributed``
* :mod:`acs_jax.batch.cpu` — XLA flags for CPU batch runs (code generator, one device per core)
"""

from acs_jax.batch.data import Batch, Reference, buckets, make_batch
from acs_jax.batch.shard import batch_mesh, init_distributed
from acs_jax.batch.stream import GridResult, as_param_batch, run_grid, run_quats

__all__ = ["Batch", "Reference", "make_batch", "buckets", "GridResult", "as_param_batch",
           "run_grid", "run_quats", "batch_mesh", "init_distributed"]
