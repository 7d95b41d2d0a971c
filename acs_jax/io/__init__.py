"""Readers and writers of recordings; :func:`load_recording` / :func:`save_recording` dispatch
on the format, :func:`validate` checks any :class:`acs_jax.Recording`.

The names load on first use (PEP 562), so a NumPy-only module of this package
(:mod:`~acs_jax.io.quat_np`, used by the C path of :mod:`acs_jax.api`) imports without JAX.
"""

import importlib

from acs_jax.io.validate import validate  # NumPy only; eager: the function shadows its module's name

__all__ = [
    "load_broad", "load_csv", "save_csv", "read_mapping", "load_npz", "save_npz", "load_recording", "save_recording",
    "FORMATS", "preset_paths", "validate",
]

_WHERE = {"load_broad": "broad", "load_csv": "csv", "read_mapping": "csv", "save_csv": "csv", "load_npz": "npz",
          "save_npz": "npz", "FORMATS": "registry", "load_recording": "registry", "preset_paths": "registry",
          "save_recording": "registry"}


def __getattr__(name):
    if name in _WHERE:
        return getattr(importlib.import_module(f"acs_jax.io.{_WHERE[name]}"), name)
    try:  # a submodule reached as an attribute (acs_jax.io.broad)
        return importlib.import_module(f"acs_jax.io.{name}")
    except ModuleNotFoundError:
        raise AttributeError(f"module 'acs_jax.io' has no attribute {name!r}") from None


def __dir__():
    return sorted(set(globals()) | set(__all__))
