"""The filter's new structure (issue 14) and its input rules (issue 16 D4, D6).

* :class:`FilterParams`: one field per ``FILTER_SPECS`` entry; ``unwrap`` is ``Spec.constrain``
  of the raw numbers; gradients come out in raw space (checked against central finite
  differences in float64, and against the chain rule through the constrained values).
* :class:`FilterConfig`: hashable, a ``jax.jit`` static argument, validated.
* The driver: ``run(chunk=C)`` does not depend on ``C``; the :class:`MetricSums` reducer
  equals the BROAD metric computed in NumPy float64 from the :class:`Outputs` reducer's
  quaternions; the shared-clock branch (``aligned=True, clock=phase`` under ``vmap``) equals
  per-lane scans.
* D6: a non-finite input is a missing sample (state held, nothing non-finite afterwards,
  the same as ``valid=False``), and gradients stay finite.
* D4: a parameter file without ``[filter]``, with top-level keys or a misspelt table is an
  error naming the file and the key / table (library and CLI).
"""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from acs_jax.filter.files import load_filter
from acs_jax.filter import (FILTER_SPECS, FilterConfig, FilterParams, Inputs, MetricSums, Outputs, Reference, Sums,
                            run, scan, scan_filter, to_inputs)
from acs_jax.metrics import broad_rmse, error_angles
from acs_jax.params import Param

from conftest import FIXTURES, REPO
from synth import constant_rate

P = FilterParams.default()
CFG = FilterConfig()


def noisy(rec, seed=0, gyr=0.003, acc=0.05, mag=0.3):
    rng = np.random.default_rng(seed)
    return rec.replace(gyr=rec.gyr + gyr * rng.normal(size=rec.gyr.shape) + np.array([0.004, -0.003, 0.002]),
                       acc=rec.acc + acc * rng.normal(size=rec.acc.shape),
                       mag=rec.mag + mag * rng.normal(size=rec.mag.shape))


# ---------------------------------------------------------------------------- FilterParams
def test_one_field_per_spec_in_spec_order():
    fields = [f.name for f in dataclasses.fields(FilterParams)]
    assert fields == [s.name for s in FILTER_SPECS]
    assert FilterParams.names() == tuple(fields)
    p = FilterParams.default()
    for s in FILTER_SPECS:
        x = getattr(p, s.name)
        assert isinstance(x, Param) and x.spec == s and FilterParams.spec(s.name) == s
    # the raw storage is the pytree: one leaf per parameter (specs are static)
    assert len(jax.tree.leaves(p)) == len(FILTER_SPECS)


def test_unwrap_is_spec_constrain_of_raw():
    rng = np.random.default_rng(0)
    raw = {s.name: jnp.asarray(rng.normal(scale=2.0), jnp.float32) for s in FILTER_SPECS}
    p = FilterParams.from_raw(raw)
    u = p.unwrap()
    assert type(u) is FilterParams
    for s in FILTER_SPECS:
        got = float(getattr(u, s.name))
        assert got == float(s.constrain(raw[s.name])) == float(p.value(s.name))
        # independently of Spec.constrain: the documented map of each kind, in float64
        r = float(raw[s.name])
        expect = {"positive": np.exp(r), "real": r,
                  "bounded": (s.lo + (s.hi - s.lo) / (1 + np.exp(-r))) if s.kind == "bounded" else None}[s.kind]
        assert got == pytest.approx(expect, rel=2e-6, abs=1e-12), s.name
    assert all(np.array_equal(a, b) for a, b in zip(jax.tree.leaves(u.unwrap()), jax.tree.leaves(u)))  # idempotent
    # the defaults round-trip: default() stores unconstrain(default) and gives the default back
    for name, v in FilterParams.default().values().items():
        assert v == pytest.approx(FilterParams.spec(name).default, rel=1e-6, abs=1e-12)


def _grad_problem():
    rec = noisy(constant_rate((0.5, -0.4, 0.7), seconds=2.4, fs=100.0, t_static=0.6, rpy0=(0.2, -0.1, 0.4)), seed=3)
    acc = rec.acc.copy()
    acc[(rec.t > 1.2) & (rec.t < 1.5), 1] += 3.0  # an external acceleration: the gate is in play
    return rec.replace(acc=acc)


# parameters with a real effect on a 2.4 s run, away from saturated regions; alignment
# times between sample instants so a small step does not cross one
ACTIVE = dict(lp_gyr_hz=40.0, lp_acc_hz=20.0, lp_mag_hz=10.0, align_settle_s=0.213, align_avg_s=0.1055,
              acc_gate_threshold=1.5, acc_gate_sharpness=2.0, acc_lp_earth_hz=0.5, mag_ref_tau=5.0, acc_noise=0.005,
              mag_noise=0.02, bias_motion_gain=1e-2, rest_hold=0.3)
CHECKED = ("acc_noise", "gyr_noise", "mag_noise", "lp_acc_hz", "acc_lp_earth_hz", "acc_lp_earth_damping",
           "acc_gate_threshold", "gravity", "lp_gyr_hz", "rest_hold", "bias_motion_gain", "init_tilt_std")


def test_grad_through_unwrap_is_raw_space_and_matches_finite_differences():
    with jax.enable_x64(True):
        rec = _grad_problem()
        x = to_inputs(rec, dtype=jnp.float64)
        qref = jnp.asarray(rec.quat_ref)
        cfg = FilterConfig(correct_every=4, dtype="float64")
        p0 = FilterParams.from_values(ACTIVE, dtype=jnp.float64)

        def loss(p):  # p stored (raw leaves) or unwrapped (value leaves): the step unwraps idempotently
            tot, head, inc = error_angles(scan_filter(p, cfg, x)[1].q, qref)
            return jnp.mean(inc**2) + 0.3 * jnp.mean(head**2)

        lf = jax.jit(loss)
        g = jax.jit(jax.grad(loss))(p0)  # a FilterParams whose Param.raw are d loss / d raw
        assert isinstance(g, FilterParams) and isinstance(g.acc_noise, Param)
        g_val = jax.jit(jax.grad(loss))(p0.unwrap())  # d loss / d value
        for name in CHECKED:
            s = FilterParams.spec(name)
            gr = float(g.raw[name])
            assert np.isfinite(gr) and gr != 0.0, name
            eps = 1e-5
            r0 = p0.raw[name]
            up = FilterParams.from_raw(dict(p0.raw, **{name: r0 + eps}))
            dn = FilterParams.from_raw(dict(p0.raw, **{name: r0 - eps}))
            fd = (float(lf(up)) - float(lf(dn))) / (2 * eps)
            assert abs(gr - fd) <= 1e-4 * max(abs(fd), abs(gr)) + 1e-12, f"{name}: grad {gr:.6e} vs fd {fd:.6e}"
            # chain rule: d/d raw = d/d value · d value/d raw (exp: the value itself; real: 1)
            dv = {"positive": float(np.exp(float(r0))), "real": 1.0}[s.kind]
            assert float(getattr(g_val, name)) * dv == pytest.approx(gr, rel=1e-9, abs=1e-15), name


# ---------------------------------------------------------------------------- FilterConfig
def test_filter_config_is_hashable_static_and_validated():
    a, b, c = FilterConfig(correct_every=5), FilterConfig(correct_every=5), FilterConfig(correct_every=6)
    assert a == b and hash(a) == hash(b) and a != c
    assert len({a, b, c, FilterConfig(use_mag=False)}) == 3
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.correct_every = 7
    traces = []

    def f(cfg, x):
        traces.append(cfg)
        return x * cfg.correct_every + (1.0 if cfg.use_mag else 0.0)

    fj = jax.jit(f, static_argnums=0)
    assert float(fj(a, jnp.float32(2.0))) == 11.0
    assert float(fj(b, jnp.float32(3.0))) == 16.0  # an equal config: no new trace
    assert len(traces) == 1
    assert float(fj(c, jnp.float32(2.0))) == 13.0
    assert float(fj(FilterConfig(correct_every=5, use_mag=False), jnp.float32(2.0))) == 10.0
    assert len(traces) == 3
    for bad in (0, 1.5, "x", -3, None):
        with pytest.raises(ValueError, match="correct_every"):
            FilterConfig(correct_every=bad)
    with pytest.raises(ValueError, match="dtype"):
        FilterConfig(dtype="float16")
    with pytest.raises(ValueError, match="use_mag"):
        FilterConfig(use_mag="yes")


def test_filter_config_toml_table_round_trip_and_errors(tmp_path):
    cfg = FilterConfig(correct_every=3, use_mag=False, dtype="float64")
    assert FilterConfig.from_toml_table(cfg.to_toml_table()) == cfg
    f = tmp_path / "p.toml"
    f.write_text("[filter]\nacc_noise = 0.01\n[config]\ncorrect_every = 3\nuse_mag = false\n")
    p, c = load_filter(f)
    assert c == FilterConfig(correct_every=3, use_mag=False) and p.values()["acc_noise"] == pytest.approx(0.01)
    f.write_text("[filter]\n[config]\ncorrect_evry = 3\n")
    with pytest.raises(ValueError, match=r"p\.toml: \[config\] unknown key\(s\) correct_evry"):
        load_filter(f)
    f.write_text("[filter]\n[config]\ncorrect_every = 0\n")
    with pytest.raises(ValueError, match=r"p\.toml: .*correct_every"):
        load_filter(f)


# ---------------------------------------------------------------------------- the driver
def test_run_does_not_depend_on_the_chunk_size():
    rec = noisy(constant_rate((0.3, -0.5, 0.4), seconds=105.0, fs=100.0, t_static=1.0), seed=1)
    x = to_inputs(rec)
    T = x.length  # 10500: C = 1000 pads the 11th chunk, 8192 the 2nd
    ref = run(P, CFG, x, chunk=T)
    assert ref.q.shape == (T, 4)
    for c in (1000, 8192):
        out = run(P, CFG, x, chunk=c)
        for name in ("q", "acc_gate", "mag_gate", "rest", "bias"):
            a, b = np.asarray(getattr(out, name)), np.asarray(getattr(ref, name))
            assert a.shape == b.shape
            assert np.max(np.abs(a - b)) <= 1e-7, (c, name, np.max(np.abs(a - b)))
    # a real recording excerpt (286 Hz, 400 samples) in chunks of 64 and 1000 (padded)
    from acs_jax.io import load_recording

    xr = to_inputs(load_recording(FIXTURES / "broad_02_excerpt.hdf5"))
    whole = np.asarray(run(P, CFG, xr, chunk=xr.length).q)
    for c in (64, 1000):
        assert np.max(np.abs(np.asarray(run(P, CFG, xr, chunk=c).q) - whole)) <= 1e-7, c


def _np_broad_angles(q, q_ref):
    """BROAD's error angles in float64 NumPy, from their definitions (acos forms): the
    earth-frame error e = q ⊗ q_ref⁻¹, total 2 acos|w|, heading 2 atan(|z|/|w|) (the
    rotation about the vertical), inclination 2 acos √(w² + z²) (what is left)."""
    q = np.asarray(q, np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    r = np.asarray(q_ref, np.float64) * np.array([1.0, -1.0, -1.0, -1.0])
    w1, x1, y1, z1 = np.moveaxis(q, -1, 0)
    w2, x2, y2, z2 = np.moveaxis(r, -1, 0)
    w = w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2
    z = w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2
    with np.errstate(invalid="ignore", divide="ignore"):
        total = 2 * np.arccos(np.clip(np.abs(w), 0, 1))
        heading = 2 * np.arctan(np.abs(z) / np.abs(w))
        incl = 2 * np.arccos(np.clip(np.sqrt(w * w + z * z), 0, 1))
    return np.stack([total, heading, incl], -1)


@pytest.mark.parametrize("fast_atan2", [False, True])
def test_metric_sums_reducer_equals_the_metric_of_the_outputs(fast_atan2):
    from acs_jax.io import load_recording

    rec = load_recording(FIXTURES / "broad_02_excerpt.hdf5")
    x = to_inputs(rec)
    qref = np.asarray(rec.quat_ref, np.float64)
    mask = rec.mask() & np.all(np.isfinite(qref), axis=1)
    assert mask.sum() > 200
    aux = Reference(quat=jnp.asarray(np.where(np.isfinite(qref), qref, np.nan), jnp.float32), mask=jnp.asarray(mask))
    q = np.asarray(run(P, CFG, x, reducer=Outputs()).q)
    e = _np_broad_angles(q, qref)
    sq = np.sum(e[mask] ** 2, axis=0)
    for chunk in (400, 128):  # one chunk; four chunks whose sums are combined
        s = run(P, CFG, x, reducer=MetricSums(fast_atan2=fast_atan2), aux=aux, chunk=chunk)
        assert isinstance(s, Sums)
        assert float(s.n) == mask.sum()
        # float32 angles of ~1e-2 rad accumulated in float32: relative 1e-4
        np.testing.assert_allclose(np.asarray(s.sq, np.float64), sq, rtol=2e-4)
    rmse = np.rad2deg(np.sqrt(np.asarray(s.sq, np.float64) / float(s.n)))
    lib = broad_rmse(q, qref, mask)
    np.testing.assert_allclose(rmse, [lib["total"], lib["heading"], lib["inclination"]], rtol=2e-4)
    assert rmse[0] > 0.05  # a real error, not a vacuous zero


def _lanes(n_lanes=3, seconds=6.0):
    recs = [noisy(constant_rate(w, seconds=seconds, fs=100.0, t_static=0.8, rpy0=r0, jitter=0.3, seed=k), seed=k)
            for k, (w, r0) in enumerate([((0.2, 0.5, -0.3), (0.1, 0.0, 0.3)), ((-0.6, 0.1, 0.4), (-0.2, 0.3, 1.0)),
                                         ((0.0, 0.0, 0.9), (0.0, 0.0, -2.0))][:n_lanes])]
    xs = [to_inputs(r) for r in recs]
    return jax.tree.map(lambda *a: jnp.stack(a), *xs)


def test_shared_clock_branch_equals_per_lane_scans():
    cfg = FilterConfig(correct_every=5)
    X = _lanes()
    T1 = 123  # the clock's phase at the second chunk's start: 123 mod 5 = 3
    X1 = jax.tree.map(lambda a: a[:, :T1], X)
    X2 = jax.tree.map(lambda a: a[:, T1:], X)

    first = jax.jit(jax.vmap(lambda x: scan(P, cfg, x, Outputs())))
    S1, _ = first(X1)
    assert bool(jnp.all(S1.aligned)), "the lanes must have aligned within the first chunk"
    ph = np.asarray(S1.phase)
    assert np.all(ph == ph[0]) and ph[0] == T1 % 5

    shared = jax.jit(lambda X, S, clk: jax.vmap(
        lambda x, s: scan(P, cfg, x, Outputs(), state=s, aligned=True, clock=clk))(X, S))
    S2, O2 = shared(X2, S1, S1.phase[0])  # one unbatched clock for all lanes

    lane = jax.jit(lambda x, s: scan(P, cfg, x, Outputs(), state=s))  # per lane, lax.cond on its own phase
    whole = jax.jit(lambda x: scan(P, cfg, x, Outputs()))
    for b in range(3):
        xb = jax.tree.map(lambda a: a[b], X2)
        sb, ob = lane(xb, jax.tree.map(lambda a: a[b], S1))
        for name in ("q", "acc_gate", "mag_gate", "rest", "bias"):
            d = np.max(np.abs(np.asarray(getattr(O2, name)[b]) - np.asarray(getattr(ob, name))))
            assert d <= 1e-6, (b, name, d)
        for a1, a2 in zip(jax.tree.leaves(jax.tree.map(lambda a: a[b], S2)), jax.tree.leaves(sb)):
            np.testing.assert_allclose(np.asarray(a1, np.float64), np.asarray(a2, np.float64), atol=1e-5, rtol=1e-5)
        # and the two chunks together are one unchunked run of the lane
        _, ow = whole(jax.tree.map(lambda a: a[b], X))
        assert np.max(np.abs(np.asarray(ow.q[T1:]) - np.asarray(O2.q[b]))) <= 1e-6
    # the branch really matters: corrections happen (the gate diagnostics change) in the second chunk
    assert float(jnp.ptp(O2.acc_gate)) > 0


# ---------------------------------------------------------------------------- D6: non-finite input
K = 299  # a correction sample with correct_every 12 (300 mod 12 = 0), well after alignment


def _d6_inputs():
    return to_inputs(noisy(constant_rate((0.4, -0.3, 0.6), seconds=6.0, fs=100.0, t_static=1.0), seed=4))


def _poison(x: Inputs, field: str, value: float, k: int) -> Inputs:
    a = np.array(getattr(x, field))
    if a.ndim == 2:
        a[k, 1] = value
    else:
        a[k] = value
    return dataclasses.replace(x, **{field: jnp.asarray(a)})


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("field", ["gyr", "acc", "mag", "temp", "dt"])
def test_non_finite_input_is_a_missing_sample(field, value):
    x = _d6_inputs()
    bad = _poison(x, field, value, K)
    missing = dataclasses.replace(x, valid=x.valid.at[K].set(False))
    out = run(P, CFG, bad, chunk=1024)
    ref = run(P, CFG, missing, chunk=1024)
    clean = run(P, CFG, x, chunk=1024)
    for name in ("q", "acc_gate", "mag_gate", "rest", "bias"):
        a = np.asarray(getattr(out, name))
        assert np.all(np.isfinite(a)), name
        np.testing.assert_array_equal(a, np.asarray(getattr(ref, name)), err_msg=name)  # the rule: a missing sample
    q = np.asarray(out.q)
    for name in ("q", "acc_gate", "mag_gate", "rest", "bias"):  # held: the output of the sample before
        a = np.asarray(getattr(out, name))
        np.testing.assert_array_equal(a[K], a[K - 1], err_msg=name)
    assert not np.array_equal(np.asarray(clean.q)[K], np.asarray(clean.q)[K - 1])  # a real sample moves it
    # and the run goes on: after the gap it tracks as the clean run does
    assert np.max(np.abs(q[K + 1:] - np.asarray(clean.q)[K + 1:])) < 5e-3


def test_gradient_is_finite_with_non_finite_samples():
    x = _d6_inputs()
    bad = _poison(_poison(_poison(x, "gyr", np.nan, K), "dt", np.inf, K + 40), "acc", -np.inf, 150)
    missing = dataclasses.replace(x, valid=x.valid.at[np.array([150, K, K + 40])].set(False))
    qref = jnp.asarray(constant_rate((0.4, -0.3, 0.6), seconds=6.0, fs=100.0, t_static=1.0).quat_ref, jnp.float32)

    def loss(p, inp):
        tot, _, _ = error_angles(scan_filter(p, CFG, inp)[1].q, qref)
        return jnp.mean(tot**2)

    vg = jax.jit(jax.value_and_grad(loss))
    v, g = vg(P, bad)
    v_ref, g_ref = vg(P, missing)
    assert np.isfinite(float(v)) and float(v) == float(v_ref)
    for name in FilterParams.names():
        gb, gm = float(g.raw[name]), float(g_ref.raw[name])
        assert np.isfinite(gb), name  # no NaN through the where (the where-gradient trap)
        assert gb == pytest.approx(gm, rel=1e-5, abs=1e-12), name
    assert abs(float(g.raw["acc_noise"])) > 0


# ---------------------------------------------------------------------------- D4: parameter files
BAD_PARAMS = {
    "top_level.toml": ("acc_noise = 0.1\n", "acc_noise"),
    "misspelt.toml": ("[fliter]\nacc_noise = 0.1\n", "fliter"),
    "no_filter.toml": ("[meta]\ndescription = \"only a description\"\n", "[filter]"),
    "empty.toml": ("", "[filter]"),
    "old_count.toml": ("[filter]\ncorrect_every = 12\n", "[config]"),
    "bad_key.toml": ("[filter]\nacc_noize = 0.1\n", "acc_noize"),
}


@pytest.mark.parametrize("name", sorted(BAD_PARAMS))
def test_bad_parameter_file_names_file_and_key(tmp_path, name):
    text, key = BAD_PARAMS[name]
    f = tmp_path / name
    f.write_text(text)
    with pytest.raises(ValueError) as e:
        load_filter(f)
    msg = str(e.value)
    assert "\n" not in msg and str(f) in msg and key in msg, msg


def test_estimate_cli_refuses_a_parameter_file_without_filter_table(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[fliter]\nacc_noise = 0.1\n")
    out = tmp_path / "x.csv"
    env = dict(os.environ, PYTHONPATH=str(REPO))
    r = subprocess.run([sys.executable, "-m", "acs_jax", "estimate", str(FIXTURES / "broad_02_excerpt.csv"),
                        "--params", str(bad), "--out", str(out)], capture_output=True, text=True, env=env,
                       cwd=tmp_path, timeout=600)
    err = r.stderr.strip().splitlines()
    assert r.returncode != 0
    assert len(err) == 1 and "bad.toml" in err[0] and "fliter" in err[0], r.stderr
    assert not out.exists()


def test_an_invalid_sample_holds_every_output_and_reports_no_rest():
    """A NaN sample mid-run (D6): q, gates and bias equal the sample before; rest is 0
    (an invalid sample says nothing about rest) while the neighbours are at rest."""
    import dataclasses as dc

    from acs_jax.io import load_recording

    rec = load_recording(FIXTURES / "broad_02_excerpt.hdf5")
    k = 80  # at rest in this excerpt
    gyr = np.array(rec.gyr)
    gyr[k] = np.nan
    x = to_inputs(dc.replace(rec, gyr=gyr))
    out = run(P, FilterConfig(correct_every=1), x, reducer=Outputs())
    ref = run(P, FilterConfig(correct_every=1), to_inputs(rec), reducer=Outputs())
    for name in ("q", "acc_gate", "mag_gate", "bias"):
        a = np.asarray(getattr(out, name))
        np.testing.assert_array_equal(a[k], a[k - 1], err_msg=name)
        np.testing.assert_array_equal(a[:k], np.asarray(getattr(ref, name))[:k], err_msg=name)
    rest = np.asarray(out.rest)
    assert rest[k] == 0.0 and rest[k - 1] > 0.9 and float(np.asarray(ref.rest)[k]) > 0.9
