"""Named, constrained parameter sets stored unconstrained, so gradient steps stay valid.

A :class:`ParamSet` is an Equinox PyTree holding one *raw* (unconstrained) scalar per
field. The user-facing (constrained) value of a field is ``spec.constrain(raw)``:

============ ============================== ===================================
kind         raw → value                    valid set
============ ============================== ===================================
``positive`` ``exp(raw)``                   (0, ∞)
``bounded``  ``lo + (hi − lo) σ(raw)``       (lo, hi)
``real``     ``raw``                        ℝ
``count``    ``raw``                        integers ≥ 1 (not differentiable:
                                            a structural setting, never freed)
============ ============================== ===================================

Every field carries a name, a unit, a default and one line saying what it trades off
(:class:`Spec`), so the TOML files, the CLI help and the firmware header are generated
from the same table. Attribute access returns the constrained value::

    p = FilterParams.default()
    p.acc_noise            # constrained value (jax scalar)
    p.raw["acc_noise"]     # what gradient descent moves
    p2 = p.replace(acc_noise=0.05)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["Spec", "ParamSet"]


@dataclass(frozen=True)
class Spec:
    """Description of one parameter: name, unit, default, trade-off, and its valid set."""

    name: str
    unit: str
    default: float
    doc: str
    kind: str = "positive"  # "positive" | "bounded" | "real" | "count"
    lo: float | None = None
    hi: float | None = None

    def unconstrain(self, value: float) -> float:
        """Raw (unconstrained) number for a user value; raises on an invalid value."""
        v = float(value)
        if not math.isfinite(v):
            raise ValueError(f"parameter {self.name} = {value!r} is not finite")
        if self.kind == "positive":
            if v <= 0:
                raise ValueError(f"parameter {self.name} must be > 0 ({self.unit}), got {v}")
            return math.log(v)
        if self.kind == "bounded":
            assert self.lo is not None and self.hi is not None
            if not (self.lo < v < self.hi):
                raise ValueError(f"parameter {self.name} must lie in ({self.lo}, {self.hi}) {self.unit}, got {v}")
            u = (v - self.lo) / (self.hi - self.lo)
            return math.log(u / (1.0 - u))
        if self.kind == "real":
            return v
        if self.kind == "count":
            if v < 1 or v != int(v) or v > 2**24:
                raise ValueError(f"parameter {self.name} must be a whole number >= 1, got {v:g}")
            return v
        raise ValueError(f"unknown kind {self.kind!r} of parameter {self.name}")

    def constrain(self, raw):
        """User value of a raw number (works on JAX arrays, differentiable)."""
        if self.kind == "positive":
            return jnp.exp(raw)
        if self.kind == "bounded":
            return self.lo + (self.hi - self.lo) * jax.nn.sigmoid(raw)
        return raw


class ParamSet(eqx.Module):
    """Base class: a dict of raw scalars keyed by field name (a PyTree of arrays)."""

    raw: dict
    SPECS: ClassVar[tuple[Spec, ...]] = ()
    SECTION: ClassVar[str] = "params"

    # --------------------------------------------------------------- creation
    @classmethod
    def spec(cls, name: str) -> Spec:
        for s in cls.SPECS:
            if s.name == name:
                return s
        raise KeyError(f"{cls.__name__} has no parameter {name!r}; known: {', '.join(cls.names())}")

    @classmethod
    def names(cls) -> tuple[str, ...]:
        return tuple(s.name for s in cls.SPECS)

    @classmethod
    def default(cls, dtype=jnp.float32):
        """All fields at their documented defaults."""
        return cls.from_values({}, dtype=dtype)

    @classmethod
    def from_values(cls, values: dict, dtype=jnp.float32):
        """From user (constrained) values; missing fields take their default."""
        unknown = set(values) - set(cls.names())
        if unknown:
            raise KeyError(f"{cls.__name__}: unknown parameter(s) {', '.join(sorted(unknown))}; known: {', '.join(cls.names())}")
        raw = {}
        for s in cls.SPECS:
            v = values.get(s.name, s.default)
            raw[s.name] = jnp.asarray(s.unconstrain(v), dtype=dtype)
        return cls(raw=raw)

    # --------------------------------------------------------------- access
    def __getattr__(self, name: str):
        if name.startswith("_") or name in ("raw", "SPECS", "SECTION"):
            raise AttributeError(name)
        try:
            raw = object.__getattribute__(self, "raw")
        except AttributeError:
            raise AttributeError(name) from None
        if name in raw:
            return type(self).spec(name).constrain(raw[name])
        raise AttributeError(f"{type(self).__name__} has no attribute or parameter {name!r}")

    def value(self, name: str):
        """Constrained value of one field."""
        return type(self).spec(name).constrain(self.raw[name])

    def values(self) -> dict[str, float]:
        """All constrained values as Python floats (not for use under jit)."""
        out = {}
        for s in self.SPECS:
            v = np.asarray(s.constrain(self.raw[s.name]))
            # float32 values are rounded to 6 significant digits (exp∘log is not exact)
            if s.kind == "count":
                out[s.name] = int(round(float(v)))
            else:
                out[s.name] = float(f"{float(v):.6g}") if v.dtype == np.float32 else float(v)
        return out

    def replace(self, **values):
        """A copy with some fields set to new user values."""
        raw = dict(self.raw)
        for k, v in values.items():
            s = type(self).spec(k)
            raw[k] = jnp.asarray(s.unconstrain(v), dtype=jnp.asarray(self.raw[k]).dtype)
        return type(self)(raw=raw)

    def astype(self, dtype):
        return type(self)(raw={k: jnp.asarray(v, dtype=dtype) for k, v in self.raw.items()})

    @property
    def dtype(self):
        return jnp.asarray(next(iter(self.raw.values()))).dtype

    # --------------------------------------------------------------- TOML
    def to_toml_table(self) -> dict:
        return self.values()

    @classmethod
    def from_toml_table(cls, table: dict, dtype=jnp.float32, *, source: str = "config"):
        try:
            return cls.from_values({k: float(v) for k, v in table.items()}, dtype=dtype)
        except (KeyError, ValueError, TypeError) as e:
            msg = e.args[0] if e.args else str(e)
            raise ValueError(f"{source}: [{cls.SECTION}] {msg}") from None

    def describe(self) -> str:
        """A human-readable table of all fields."""
        lines = []
        vals = self.values()
        for s in self.SPECS:
            lines.append(f"{s.name:28s} = {vals[s.name]:<12.6g} [{s.unit}]  {s.doc}")
        return "\n".join(lines)
