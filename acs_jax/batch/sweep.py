"""Parameter sweeps: P parameter sets × R recordings → the BROAD metric of every pair.

:func:`grid_params` builds the P sets of a full grid over some :class:`FilterParams`
fields (the others fixed at ``base``); :func:`sweep` evaluates them on a
:class:`~acs_jax.batch.data.Batch` with :func:`~acs_jax.batch.stream.run_grid`,
``max_pairs`` pairs per batched call so the carried state (≈ 140 B per pair) and the
per-step temporaries fit the device, with a tqdm bar over the calls.

The summary over recordings is the BROAD one: the mean over recordings of the
per-recording RMSE (total, heading, inclination, degrees).

The structural settings (:class:`~acs_jax.filter.config.FilterConfig`: ``correct_every``,
``use_mag``) are static, one per compiled batch: they are not sweepable parameters. A sweep
over ``correct_every`` runs one sweep (one batch) per value, each with
``config.replace(correct_every=N)``.
"""

from __future__ import annotations

import itertools
import sys
from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from acs_jax.batch.data import Batch
from acs_jax.batch.stream import run_grid
from acs_jax.calibration.model import Calibration
from acs_jax.filter.config import FilterConfig
from acs_jax.filter.params import FilterParams

__all__ = ["axis_values", "grid_params", "SweepResult", "sweep", "METRICS", "CONFIG_NOT_SWEPT"]

METRICS = ("total", "heading", "inclination")


def axis_values(start: float, stop: float, num: int, log: bool = False) -> np.ndarray:
    """``num`` values from ``start`` to ``stop`` inclusive, linearly or log-spaced."""
    if num < 1:
        raise ValueError(f"need at least one value, got num={num}")
    if log:
        if start <= 0 or stop <= 0:
            raise ValueError(f"log spacing needs positive bounds, got {start}:{stop}")
        return np.geomspace(start, stop, num)
    return np.linspace(start, stop, num)


CONFIG_NOT_SWEPT = ("{name} is a FilterConfig setting (static: one compiled correction schedule / mode per batch), "
                    "not a swept parameter: run one sweep per value ([config] {name} = ... in --params FILE)")


def check_sweepable(name: str) -> None:
    """A KeyError with a useful message unless ``name`` is a :class:`FilterParams` field."""
    import dataclasses

    if name in {f.name for f in dataclasses.fields(FilterConfig)}:
        raise KeyError(CONFIG_NOT_SWEPT.format(name=name))
    FilterParams.spec(name)  # raises KeyError naming the unknown parameter


def grid_params(base: FilterParams, axes: dict[str, np.ndarray]) -> tuple[FilterParams, np.ndarray]:
    """All combinations of ``axes`` (name → values; first name varies slowest).

    Returns a FilterParams with raw leaves of shape (P,) and the (P, k) grid of user values.
    """
    names = list(axes)
    for n in names:
        check_sweepable(n)
    points = np.asarray(list(itertools.product(*[np.asarray(axes[n], float) for n in names])), float).reshape(-1, len(names))
    P = points.shape[0]
    raw = {}
    for s in FilterParams.SPECS:
        base_raw = np.asarray(base.raw[s.name], np.float64)
        if s.name in axes:
            j = names.index(s.name)
            raw[s.name] = np.asarray([s.unconstrain(v) for v in points[:, j]], np.float64)
        else:
            raw[s.name] = np.full(P, float(base_raw))
    dtype = base.dtype
    return FilterParams.from_raw({k: jnp.asarray(v, dtype) for k, v in raw.items()}), points


@dataclass(frozen=True)
class SweepResult:
    """``rmse`` (P, R, 3) degrees per pair; ``mean`` (P, 3) over recordings; grid ``points``
    (P, k) for parameter ``names``; the recording ``names``."""

    names: tuple[str, ...]
    points: np.ndarray
    recordings: tuple[str, ...]
    rmse: np.ndarray

    @property
    def mean(self) -> np.ndarray:
        return self.rmse.mean(axis=1)

    def best(self, metric: str = "total") -> int:
        """Index of the grid point with the lowest mean ``metric`` RMSE."""
        return int(np.nanargmin(self.mean[:, METRICS.index(metric)]))


def sweep(params: FilterParams, config: FilterConfig, batch: Batch, *, calib: Calibration | None = None, names=(),
          points=None, max_pairs: int = 1 << 16, chunk: int = 4096, unroll: int = 1, mesh=None,
          progress: bool | None = None) -> SweepResult:
    """BROAD RMSE of every (parameter set, recording) pair, ``max_pairs`` pairs per call;
    ``config`` (one correction schedule and mode) and ``calib`` shared by all pairs."""
    from tqdm import tqdm

    P = int(np.shape(next(iter(params.raw.values())))[0])
    per = min(P, max(1, max_pairs // batch.R))  # sets per call; the last call is padded to the same shape
    out = np.empty((P, batch.R, 3))
    with tqdm(total=P, desc="sweep", unit="set", file=sys.stderr, disable=(progress is False)) as bar:
        for a in range(0, P, per):
            b = min(P, a + per)
            idx = np.minimum(np.arange(a, a + per), P - 1)
            sub = FilterParams.from_raw({k: v[idx] for k, v in params.raw.items()})
            g = run_grid(sub, config, batch, calib=calib, chunk=chunk, unroll=unroll, mesh=mesh,
                         shard_axis="params" if mesh else None, progress=False)
            out[a:b] = g.rmse_deg[: b - a]
            bar.update(b - a)
    pts = np.zeros((P, 0)) if points is None else np.asarray(points)
    return SweepResult(tuple(names), pts, batch.names, out)
