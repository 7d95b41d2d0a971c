"""Frozen filter constants as data, and the constants of the shipped parameter files
computed ahead of time (no JAX imported).

A :class:`Constant` is one entry of ``acs_params.h``: a name, its float32 value(s), unit
and meaning. :mod:`acs_jax.export.constants` computes them with JAX, in the same float32
operations as the JAX step. Importing JAX and tracing those operations costs about 3 s, which
is most of the first C run on a new machine (``acs-jax estimate`` with an empty cache). So the
constants of the parameter files the package ships (``configs/*.toml``) are computed once
by ``python -m acs_jax.export.precompute`` and stored in :data:`PRECOMPUTED`, keyed by the
SHA-256 of the file's bytes. Each entry also records :func:`code_fingerprint`, the SHA-256 of the
Python that decides the constants. An entry whose fingerprint differs from the running
code's is ignored, so a stale table costs time and never gives a wrong constant. The JAX
path then runs, and ``tests/test_precomputed.py`` fails until the table is rewritten.
The values are stored as exact float32 hex strings.
"""

from __future__ import annotations

import functools
import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["Constant", "PRECOMPUTED", "CODE_FILES", "code_fingerprint", "constants_to_json", "constants_from_json",
           "precomputed_constants", "file_sha256", "DEFAULTS_KEY"]

_PKG = Path(__file__).resolve().parents[1]
PRECOMPUTED = Path(__file__).resolve().parent / "precomputed.json"
# the Python that decides the constants' values (parameter specs and transforms, the
# shared filter constants, the derivation itself, the TOML reader)
CODE_FILES = ("params.py", "config.py", "filter/params.py", "filter/ops.py", "filter/files.py", "filter/config.py",
              "export/constants.py", "export/frozen.py")


@dataclass(frozen=True)
class Constant:
    """One header entry: C macro name, float32 value(s), unit and meaning."""

    name: str
    value: np.ndarray  # float32, scalar or flat array (row-major)
    unit: str
    doc: str
    used: bool = True  # False: informational only (the C does not read it)


@functools.lru_cache(maxsize=1)
def code_fingerprint() -> str:
    """SHA-256 (hex) over :data:`CODE_FILES`."""
    h = hashlib.sha256(b"acs_jax constants v1")
    for n in CODE_FILES:
        h.update(n.encode() + b"\0")
        try:
            h.update((_PKG / n).read_bytes())
        except OSError:
            h.update(b"(missing)")
    return h.hexdigest()


def file_sha256(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _hex(x) -> str:
    return float(np.float32(x)).hex()


def constants_to_json(consts: list[Constant]) -> list[dict]:
    """JSON-able entries; values as exact hex strings (``float.hex`` of the float32)."""
    out = []
    for c in consts:
        v = np.asarray(c.value, np.float32)
        val = _hex(v) if v.ndim == 0 else [_hex(x) for x in v.reshape(-1)]
        out.append({"name": c.name, "value": val, "unit": c.unit, "doc": c.doc, "used": bool(c.used)})
    return out


def constants_from_json(items: list[dict]) -> list[Constant]:
    """Inverse of :func:`constants_to_json` (bit-exact)."""
    out = []
    for d in items:
        v = d["value"]
        arr = (np.float32(float.fromhex(v)) if isinstance(v, str)
               else np.array([float.fromhex(x) for x in v], np.float32))
        out.append(Constant(d["name"], np.asarray(arr, np.float32), d["unit"], d["doc"], bool(d["used"])))
    return out


@functools.lru_cache(maxsize=1)
def _table() -> dict:
    try:
        data = json.loads(PRECOMPUTED.read_text())
    except (OSError, ValueError):
        return {}
    if not isinstance(data, dict) or data.get("code_fingerprint") != code_fingerprint():
        return {}  # stale or missing: the JAX path computes them
    return data.get("files", {})


DEFAULTS_KEY = "defaults"  # the table's key of FilterParams.default() (no file)


def precomputed_constants(params_path=None) -> list[Constant] | None:
    """The filter constants of a parameter file (None: :meth:`FilterParams.default`, the
    parameters a run without ``--params`` takes) when the table holds them for the running
    code (a file by its bytes' SHA-256); else None."""
    if params_path is None:
        key = DEFAULTS_KEY
    else:
        try:
            key = file_sha256(params_path)
        except OSError:
            return None
    entry = _table().get(key)
    return None if entry is None else constants_from_json(entry["constants"])
