"""Named, constrained parameter sets stored unconstrained, so gradient steps stay valid.

A :class:`ParamSet` is an Equinox module with **one field per parameter**. Each field holds
a :class:`Param`: the *raw* (unconstrained) number that gradient descent moves, and the
parameter's :class:`Spec` (static: name, unit, default, trade-off, valid set). The user
value of a field is ``spec.constrain(raw)``:

============ ============================== ===================================
kind         raw → value                    valid set
============ ============================== ===================================
``positive`` ``exp(raw)``                   (0, ∞)
``bounded``  ``lo + (hi − lo) σ(raw)``       (lo, hi)
``real``     ``raw``                        ℝ
============ ============================== ===================================

:meth:`ParamSet.unwrap` gives the same class with every field replaced by its
constrained value (a plain array), which is what the filter reads; it is differentiable,
so ``jax.grad`` of a loss of ``params`` gives gradients with respect to the raw numbers::

    p = FilterParams.default()
    v = p.unwrap()
    v.acc_noise                  # constrained value (jax scalar)
    p.acc_noise.raw              # what gradient descent moves
    p.value("acc_noise")         # the same value, by name
    p2 = p.replace(acc_noise=0.05)

A subclass declares its fields (``acc_noise: Param``) in the order of its ``SPECS``
table; the table, the TOML files, the CLI help and the firmware header all come from it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import ClassVar, Union

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

__all__ = ["Spec", "Param", "ParamSet", "ParamValue"]


@dataclass(frozen=True)
class Spec:
    """Description of one parameter: name, unit, default, trade-off, and its valid set."""

    name: str
    unit: str
    default: float
    doc: str
    kind: str = "positive"  # "positive" | "bounded" | "real"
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
        raise ValueError(f"unknown kind {self.kind!r} of parameter {self.name}")

    def constrain(self, raw):
        """User value of a raw number (works on JAX arrays, differentiable)."""
        if self.kind == "positive":
            return jnp.exp(raw)
        if self.kind == "bounded":
            return self.lo + (self.hi - self.lo) * jax.nn.sigmoid(raw)
        return raw

    def constrain_np(self, raw) -> np.ndarray:
        """:meth:`constrain` in NumPy (host code that must not import or trace JAX)."""
        raw = np.asarray(raw)
        if self.kind == "positive":
            return np.exp(raw)
        if self.kind == "bounded":
            return self.lo + (self.hi - self.lo) / (1.0 + np.exp(-raw))
        return raw


class Param(eqx.Module):
    """One stored parameter: its raw (unconstrained) number and its (static) spec."""

    raw: Float[Array, "..."]
    spec: Spec = eqx.field(static=True)

    @property
    def value(self):
        """The constrained (user) value."""
        return self.spec.constrain(self.raw)


ParamValue = Union[Param, Float[Array, "..."]]  # a stored Param, or its value after unwrap()


def _is_param(x) -> bool:
    return isinstance(x, Param)


class ParamSet(eqx.Module):
    """Base class: one :class:`Param` field per entry of ``SPECS`` (same names, same order)."""

    SPECS: ClassVar[tuple[Spec, ...]] = ()
    SECTION: ClassVar[str] = "params"

    def __init_subclass__(cls, **kw):
        super().__init_subclass__(**kw)
        if cls.SPECS:
            declared = tuple(k for k in cls.__dict__.get("__annotations__", {}) if not k.isupper())
            if declared != tuple(s.name for s in cls.SPECS):
                raise TypeError(f"{cls.__name__}: fields {declared} do not match SPECS {tuple(s.name for s in cls.SPECS)}")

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
    def from_raw(cls, raw: dict):
        """From raw (unconstrained) numbers, one per field (arrays of any common shape)."""
        missing = set(cls.names()) - set(raw)
        unknown = set(raw) - set(cls.names())
        if missing or unknown:
            raise KeyError(f"{cls.__name__}.from_raw: missing {sorted(missing)}, unknown {sorted(unknown)}")
        return cls(**{s.name: Param(raw[s.name], s) for s in cls.SPECS})

    @classmethod
    def from_values(cls, values: dict, dtype=jnp.float32):
        """From user (constrained) values; missing fields take their default."""
        unknown = set(values) - set(cls.names())
        if unknown:
            raise KeyError(f"{cls.__name__}: unknown parameter(s) {', '.join(sorted(unknown))}; known: {', '.join(cls.names())}")
        return cls.from_raw({s.name: jnp.asarray(s.unconstrain(values.get(s.name, s.default)), dtype=dtype)
                             for s in cls.SPECS})

    # --------------------------------------------------------------- access
    @property
    def raw(self) -> dict:
        """``{name: raw array}`` (what gradient descent moves)."""
        return {s.name: getattr(self, s.name).raw for s in type(self).SPECS}

    def unwrap(self):
        """The same class with every field its constrained value (idempotent)."""
        return jax.tree.map(lambda x: x.value if _is_param(x) else x, self, is_leaf=_is_param)

    def value(self, name: str):
        """Constrained value of one field."""
        x = getattr(self, name)
        return x.value if _is_param(x) else x

    def values(self) -> dict[str, float]:
        """All constrained values as Python floats (not for use under jit)."""
        out = {}
        for s in self.SPECS:
            x = getattr(self, s.name)
            raw = np.asarray(x.raw if _is_param(x) else s.unconstrain(float(x)))
            v = np.asarray(s.constrain(jnp.asarray(raw)))
            # float32 values are rounded to 6 significant digits (exp∘log is not exact)
            out[s.name] = float(f"{float(v):.6g}") if v.dtype == np.float32 else float(v)
        return out

    def replace(self, **values):
        """A copy with some fields set to new user values."""
        changes = {}
        for k, v in values.items():
            s = type(self).spec(k)
            changes[k] = Param(jnp.asarray(s.unconstrain(v), dtype=jnp.asarray(getattr(self, k).raw).dtype), s)
        return dataclasses.replace(self, **changes)

    def astype(self, dtype):
        return type(self).from_raw({k: jnp.asarray(v, dtype=dtype) for k, v in self.raw.items()})

    @property
    def dtype(self):
        x = getattr(self, type(self).SPECS[0].name)
        return jnp.asarray(x.raw if _is_param(x) else x).dtype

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
