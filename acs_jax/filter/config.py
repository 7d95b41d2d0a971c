"""The filter's static structure: :class:`FilterConfig` (hashable, never differentiated).

:class:`acs_jax.filter.params.FilterParams` holds what gradient descent may move (noise
densities, time constants, thresholds); :class:`FilterConfig` holds what changes the
*shape* of the computation and so is fixed at compile time (a ``jax.jit`` static
argument, a ``#define``/settings struct in the C):

``correct_every``
    N ≥ 1: the accelerometer/magnetometer paths and both Kalman corrections run on every
    N-th sample (a clock from the first sample); the gyro is integrated at every sample.
    1 is the per-sample filter of the paper.
``use_mag``
    False runs the 6-axis filter (roll/pitch absolute, yaw from the gyro alone).
``dtype``
    the floating-point type of the state and the parameters (``"float32"`` as on the
    microcontroller, ``"float64"`` for references).

In TOML it is the ``[config]`` table beside ``[filter]`` (see ``configs/default.toml``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

__all__ = ["FilterConfig", "CONFIG_DOCS"]

CONFIG_DOCS = {
    "correct_every": ("samples", "accelerometer/magnetometer paths and Kalman corrections once every N samples "
                      "(the gyro integrated at every sample): 1 corrects at every sample; the microcontroller "
                      "cost per sample is the propagation plus 1/N of a correction"),
    "use_mag": ("-", "false: 6-axis filter (roll/pitch absolute, yaw from the gyro alone)"),
    "dtype": ("-", "float32 (as the firmware) or float64 (reference runs)"),
}


@dataclass(frozen=True)
class FilterConfig:
    """Structural settings of the filter (see the module docstring)."""

    correct_every: int = 12
    use_mag: bool = True
    dtype: str = "float32"

    def __post_init__(self):
        n = self.correct_every
        if isinstance(n, bool) or not isinstance(n, int):
            if isinstance(n, float) and n.is_integer():
                object.__setattr__(self, "correct_every", int(n))
            else:
                raise ValueError(f"[config] correct_every must be a whole number >= 1, got {n!r}")
        if not 1 <= self.correct_every <= 2**24:
            raise ValueError(f"[config] correct_every must be a whole number >= 1, got {self.correct_every}")
        if not isinstance(self.use_mag, bool):
            raise ValueError(f"[config] use_mag must be true or false, got {self.use_mag!r}")
        if self.dtype not in ("float32", "float64"):
            raise ValueError(f"[config] dtype must be \"float32\" or \"float64\", got {self.dtype!r}")

    def replace(self, **changes) -> "FilterConfig":
        return dataclasses.replace(self, **changes)

    @property
    def jnp_dtype(self):
        import jax.numpy as jnp

        return jnp.float32 if self.dtype == "float32" else jnp.float64

    def to_toml_table(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_toml_table(cls, table: dict, *, source: str = "config") -> "FilterConfig":
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(table) - known)
        if unknown:
            raise ValueError(f"{source}: [config] unknown key(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")
        try:
            return cls(**table)
        except ValueError as e:
            raise ValueError(f"{source}: {e}") from None
