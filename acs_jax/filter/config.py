"""The filter's static structure: :class:`FilterConfig` (hashable, never differentiated).

:class:`acs_jax.filter.params.FilterParams` holds what gradient descent may move (noise
densities, time constants, thresholds); :class:`FilterConfig` holds what changes the
*shape* of the computation and so is fixed at compile time (a ``jax.jit`` static
argument, a ``#define``/settings struct in the C):

``correct_every``
    N ≥ 1: the accelerometer/magnetometer paths and both Kalman corrections run on every
    N-th sample (a clock from the first sample); the gyro is integrated at every sample.
    1 is the per-sample filter of the paper.
``correction_hz``
    the correction schedule set in time: with it (and ``correct_every`` left out), the
    number of samples per correction is derived from the recording's sample rate,
    ``N = max(1, round(f_s / correction_hz))`` (:meth:`FilterConfig.for_rate`), so one
    configuration serves every rate. An explicit ``correct_every`` wins.
``use_mag``
    False runs the 6-axis filter (roll/pitch absolute, yaw from the gyro alone).
``gyr_range``, ``acc_range``, ``mag_range``
    the sensors' measurement ranges (per axis: rad/s, m/s², µT; None = unknown). A reading
    at ≥ 99.9 % of its range is *clipped*: it is flagged in the output, and the filter stops
    trusting it — a clipped gyro inflates the tilt and heading variances by ``(range·dt)²``
    (the true rate is unknown beyond the range, so the next corrections pull harder), a
    clipped accelerometer sample in a correction interval skips that tilt update, a clipped
    magnetometer skips the heading update.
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
    "correction_hz": ("Hz", "correction rate when correct_every is not given: N = round(sample rate / correction_hz)"),
    "use_mag": ("-", "false: 6-axis filter (roll/pitch absolute, yaw from the gyro alone)"),
    "gyr_range": ("rad/s", "gyro measurement range per axis (readings at the range are clipped: flagged, distrusted)"),
    "acc_range": ("m/s^2", "accelerometer measurement range per axis"),
    "mag_range": ("uT", "magnetometer measurement range per axis"),
    "dtype": ("-", "float32 (as the firmware) or float64 (reference runs)"),
}


@dataclass(frozen=True)
class FilterConfig:
    """Structural settings of the filter (see the module docstring)."""

    correct_every: int | None = 12
    use_mag: bool = True
    dtype: str = "float32"
    correction_hz: float | None = None
    gyr_range: float | None = None
    acc_range: float | None = None
    mag_range: float | None = None

    def __post_init__(self):
        for name in ("correction_hz", "gyr_range", "acc_range", "mag_range"):
            v = getattr(self, name)
            if v is not None:
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not (0 < float(v) < float("inf")):
                    raise ValueError(f"[config] {name} must be a positive number, got {v!r}")
                object.__setattr__(self, name, float(v))
        n = self.correct_every
        if n is None:
            if self.correction_hz is None:
                raise ValueError("[config] give correct_every (samples) or correction_hz (Hz)")
        elif isinstance(n, bool) or not isinstance(n, int):
            if isinstance(n, float) and n.is_integer():
                object.__setattr__(self, "correct_every", int(n))
            else:
                raise ValueError(f"[config] correct_every must be a whole number >= 1, got {n!r}")
        if self.correct_every is not None and not 1 <= self.correct_every <= 2**24:
            raise ValueError(f"[config] correct_every must be a whole number >= 1, got {self.correct_every}")
        if not isinstance(self.use_mag, bool):
            raise ValueError(f"[config] use_mag must be true or false, got {self.use_mag!r}")
        if self.dtype not in ("float32", "float64"):
            raise ValueError(f"[config] dtype must be \"float32\" or \"float64\", got {self.dtype!r}")

    @classmethod
    def shipped(cls) -> "FilterConfig":
        """The shipped default (``configs/default.toml``): corrections at 24 Hz at any sample
        rate (``FilterConfig()`` itself keeps ``correct_every = 12``, the same schedule at
        BROAD's 286 Hz, for code that scans without a recording's rate at hand)."""
        return cls(correct_every=None, correction_hz=24.0)

    def replace(self, **changes) -> "FilterConfig":
        return dataclasses.replace(self, **changes)

    @property
    def resolved(self) -> bool:
        return self.correct_every is not None

    def for_rate(self, rate_hz: float) -> "FilterConfig":
        """The config with ``correct_every`` fixed for a sample rate (a no-op when it is given)."""
        if self.correct_every is not None:
            return self
        r = float(rate_hz)
        if not (r > 0 and r < float("inf")):
            raise ValueError(f"sample rate must be positive to derive correct_every, got {rate_hz!r}")
        return dataclasses.replace(self, correct_every=max(1, int(round(r / self.correction_hz))))

    def for_dt(self, dt) -> "FilterConfig":
        """:meth:`for_rate` of the median of time steps ``dt`` (s; host arrays)."""
        if self.correct_every is not None:
            return self
        import numpy as np

        d = np.asarray(dt, np.float64)
        d = d[np.isfinite(d) & (d > 0)]
        if d.size == 0:
            raise ValueError("no positive time step to derive correct_every from")
        return self.for_rate(1.0 / float(np.median(d)))

    @property
    def samples_per_correction(self) -> int:
        """``correct_every`` of a resolved config (raises with a hint otherwise)."""
        if self.correct_every is None:
            raise ValueError("FilterConfig: the schedule is set in Hz (correction_hz); resolve it for the recording's "
                             "rate first: config.for_rate(rate_hz) or config.for_dt(dt)")
        return self.correct_every

    @property
    def jnp_dtype(self):
        import jax.numpy as jnp

        return jnp.float32 if self.dtype == "float32" else jnp.float64

    def to_toml_table(self) -> dict:
        return {k: v for k, v in dataclasses.asdict(self).items() if v is not None}

    @classmethod
    def from_toml_table(cls, table: dict, *, source: str = "config") -> "FilterConfig":
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(table) - known)
        if unknown:
            raise ValueError(f"{source}: [config] unknown key(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")
        table = dict(table)
        if "correction_hz" in table and "correct_every" not in table:
            table["correct_every"] = None
        try:
            return cls(**table)
        except ValueError as e:
            raise ValueError(f"{source}: {e}") from None
