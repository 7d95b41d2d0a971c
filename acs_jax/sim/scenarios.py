"""Registry of simulation scenarios (``acs-jax simulate --list``).

A scenario is a function ``make(seconds: float | None, seed: int, **options) -> IdealMotion``
(or a list of them for multi-part sessions) registered with :func:`scenario`. Modules that
define scenarios are listed in ``_MODULES`` and imported on first use.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Callable

__all__ = ["Scenario", "scenario", "get_scenario", "list_scenarios"]

_MODULES = ("acs_jax.sim.rigs", "acs_jax.sim.experiments", "acs_jax.sim.hexapod", "acs_jax.sim.disturbances",
            "acs_jax.sim.hand_motion")
_REGISTRY: dict[str, "Scenario"] = {}
_loaded = False


@dataclass(frozen=True)
class Scenario:
    name: str
    summary: str
    make: Callable
    default_seconds: float | None = None


def scenario(name: str, summary: str, default_seconds: float | None = None):
    """Decorator registering ``make`` under ``name``."""

    def deco(fn):
        _REGISTRY[name] = Scenario(name, summary, fn, default_seconds)
        return fn

    return deco


def _load():
    global _loaded
    if _loaded:
        return
    for m in _MODULES:
        try:
            importlib.import_module(m)
        except ModuleNotFoundError as e:
            if e.name != m:
                raise
    _loaded = True


def get_scenario(name: str) -> Scenario:
    _load()
    if name not in _REGISTRY:
        raise KeyError(f"unknown scenario {name!r}; known: {', '.join(sorted(_REGISTRY))}")
    return _REGISTRY[name]


def list_scenarios() -> list[Scenario]:
    _load()
    return [_REGISTRY[k] for k in sorted(_REGISTRY)]
