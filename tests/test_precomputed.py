"""The precomputed constants of the shipped parameter files (:mod:`acs_jax.export.frozen`):
current for the running code, bit-equal to JAX's, and the first C run of a new machine
builds from them without importing JAX and gives the library the JAX export gives."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from acs_jax.config import CONFIG_DIR
from acs_jax.export import frozen
from acs_jax.export.constants import filter_constants
from acs_jax.export.firmware import render_params_header
from acs_jax.export.header import header_from_constants
from acs_jax.export.precompute import build_table, shipped_parameter_files
from acs_jax.filter.files import load_filter
from conftest import FIXTURES

needs_cc = pytest.mark.skipif(shutil.which("gcc") is None, reason="no C compiler")


def test_table_is_current():
    """The stored table equals what JAX computes now (else: run `python -m acs_jax.export.precompute`)."""
    stored = json.loads(frozen.PRECOMPUTED.read_text())
    assert stored["code_fingerprint"] == frozen.code_fingerprint(), \
        "the constant code changed: run `python -m acs_jax.export.precompute`"
    assert stored == build_table(), "run `python -m acs_jax.export.precompute`"
    names = {e["file"] for e in stored["files"].values()}
    assert "default.toml" in names and len(names) == len(shipped_parameter_files()) + 1


@pytest.mark.parametrize("name", [None, "default.toml", "tuned_broad_6d.toml"])
def test_precomputed_bit_equal_and_same_header(name):
    path = None if name is None else CONFIG_DIR / name
    params, cfg = load_filter(path)
    pre = frozen.precomputed_constants(path)
    jx = filter_constants(params)
    assert [c.name for c in pre] == [c.name for c in jx]
    for a, b in zip(pre, jx):
        assert np.asarray(a.value).tobytes() == np.asarray(b.value, np.float32).tobytes(), a.name
        assert (a.unit, a.doc, a.used) == (b.unit, b.doc, b.used)
    for rate in (286.0, 50.0):
        for use_mag in (True, False):
            c = cfg.for_rate(rate).replace(use_mag=use_mag) if cfg.correct_every is None else cfg.replace(use_mag=use_mag)
            assert header_from_constants(pre, config=c) == render_params_header(params, None, config=c)


def test_stale_table_is_ignored(monkeypatch, tmp_path):
    """A table written by other code (another fingerprint) gives nothing: the JAX path runs."""
    data = json.loads(frozen.PRECOMPUTED.read_text())
    data["code_fingerprint"] = "0" * 64
    p = tmp_path / "precomputed.json"
    p.write_text(json.dumps(data))
    monkeypatch.setattr(frozen, "PRECOMPUTED", p)
    frozen._table.cache_clear()
    try:
        assert frozen.precomputed_constants(None) is None
        assert frozen.precomputed_constants(CONFIG_DIR / "default.toml") is None
    finally:
        frozen._table.cache_clear()
    # a file that is not in the table
    other = tmp_path / "mine.toml"
    other.write_text((CONFIG_DIR / "default.toml").read_text() + "\n# edited\n")
    assert frozen.precomputed_constants(other) is None


@needs_cc
def test_cold_c_run_without_jax_equals_jax_export(tmp_path):
    """With an empty cache, the C backend builds from the table (no JAX in the process, the
    helper's build included) and its attitudes equal the library exported through JAX."""
    from acs_jax.export.host import host_filter
    from acs_jax.io import load_recording

    rec = load_recording(FIXTURES / "broad_02_excerpt.csv")
    np.savez(tmp_path / "in.npz", gyr=rec.gyr, acc=rec.acc, mag=rec.mag, t=rec.t)
    code = textwrap.dedent(f"""
        import sys, numpy as np
        import acs_jax
        from acs_jax.api import _c_filter_light, FilterSource, _median_dt
        d = np.load({str(tmp_path / 'in.npz')!r})
        res = acs_jax.estimate(d["gyr"], d["acc"], d["mag"], t=d["t"], backend="c")
        assert res.backend == "c", res.backend
        np.save({str(tmp_path / 'q.npy')!r}, res.quat)
        light = _c_filter_light(FilterSource(), True, None, _median_dt(np.diff(d["t"])))
        print("jax" in sys.modules, light is not None)
    """)
    env = {**os.environ, "ACS_JAX_CACHE": str(tmp_path / "cache")}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["False", "True"], r.stdout
    q_light = np.load(tmp_path / "q.npy")

    params, cfg = load_filter(None)
    dt = np.diff(rec.t)
    c = cfg.for_dt(dt)
    f = host_filter(params, None, config=c, workdir=tmp_path / "jaxfw")
    dts = np.concatenate([[dt[0]], dt]).astype(np.float32)
    q_jax, _ = f.run(rec.gyr, rec.acc, rec.mag, None, dts)
    np.testing.assert_array_equal(q_light, q_jax)
