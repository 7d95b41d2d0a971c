"""Which parameters are fitted: a free subset of :class:`FilterParams` (and of the calibration).

Gradient descent moves the *raw* (unconstrained) scalars of the free fields only
(the ``Param.raw`` of each field: log for positive fields, logit for bounded ones), so every
step stays in the valid set. Fixed fields keep their values. Calibration parameters
(:class:`acs_jax.calibration.model.Calibration` leaves such as ``gyr_b``, ``acc_M``) can be
freed jointly; they are real-valued and moved as they are.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax.numpy as jnp

from acs_jax.calibration.model import Calibration
from acs_jax.filter.params import FilterParams

__all__ = ["FreeSet"]

CALIB_FIELDS = ("acc_M", "acc_b", "gyr_M", "gyr_b", "mag_M", "mag_b",
                "acc_temp_bias", "acc_temp_scale", "gyr_temp_bias", "gyr_temp_scale")


@dataclass(frozen=True)
class FreeSet:
    """Names of the free filter fields and calibration leaves.

    ``theta`` (what the optimiser moves) is ``{"filter": {name: raw}, "calib": {field: array}}``.
    """

    filter: tuple[str, ...]
    calib: tuple[str, ...] = ()

    def __post_init__(self):
        if "correct_every" in self.filter:
            raise ValueError("correct_every: a structural setting ([config]), not fitted by gradient descent "
                             "(compare values with `acs-jax sweep` instead)")
        known = set(FilterParams.names())
        bad = [n for n in self.filter if n not in known]
        if bad:
            raise ValueError(f"unknown filter parameter(s) {', '.join(bad)}; known: {', '.join(FilterParams.names())}")
        badc = [n for n in self.calib if n not in CALIB_FIELDS]
        if badc:
            raise ValueError(f"unknown calibration field(s) {', '.join(badc)}; known: {', '.join(CALIB_FIELDS)}")
        if not self.filter and not self.calib:
            raise ValueError("no free parameters: list some in [tune] free")

    def theta(self, params: FilterParams, calib: Calibration | None) -> dict:
        """Free raw values taken from a full parameter set."""
        th = {"filter": {n: jnp.asarray(params.raw[n]) for n in self.filter}}
        if self.calib:
            c = Calibration.identity(params.dtype) if calib is None else calib
            th["calib"] = {n: jnp.asarray(getattr(c, n)) for n in self.calib}
        return th

    def merge(self, theta: dict, params: FilterParams, calib: Calibration | None):
        """``(FilterParams, Calibration | None)`` with the free entries replaced by ``theta``."""
        raw = dict(params.raw)
        raw.update(theta["filter"])
        p = FilterParams.from_raw(raw)
        if not self.calib:
            return p, calib
        c = Calibration.identity(params.dtype) if calib is None else calib
        for n, v in theta["calib"].items():
            c = _replace(c, n, v)
        return p, c


def _replace(c: Calibration, name: str, value):
    import equinox as eqx

    return eqx.tree_at(lambda x: getattr(x, name), c, value)
