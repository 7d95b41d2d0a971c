"""Corpus tuning (acs_jax.tune.corpus, acs_jax.tune.multi): the multi-part loss is the weighted
mean of independently computed single-part losses (or, group-robust, their smooth maximum), its
gradient matches central finite differences, early stopping keeps the best-validation parameters
(group-robust: never a set worse on any part), the held-out group never
enters a fold's training, the sim training seeds are not the benchmark's, and the Rasteiro
pre-alignment undoes a known constant misalignment."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from acs_jax.filter.config import FilterConfig
from acs_jax.filter.params import FilterParams
from acs_jax.tune.corpus import CorpusPart, align_reference, source_of, split_sources, training_parts
from acs_jax.tune.free import FreeSet
from acs_jax.tune.losses import LossSpec
from acs_jax.tune.multi import CorpusTrainer, PartData, part_data
from acs_jax.tune.objective import dataset_loss, make_data
from acs_jax.tune.synthetic import synthetic_recording
from acs_jax.tune.train import TrainSettings

FREE = FreeSet(("gyr_noise", "acc_noise", "mag_noise"))
SPEC = LossSpec(w_total=1.0, reduce="rmse")
CHUNK = 32


@pytest.fixture(scope="module")
def x64():
    """float64 for this module's tests only (restored at teardown)."""
    ctx = jax.enable_x64(True)
    ctx.__enter__()
    yield
    ctx.__exit__(None, None, None)


def _part(rate, seeds, name, val_seeds=(), seconds=8.0, seg_len=None):
    recs = [synthetic_recording(seconds, rate, seed=s, name=f"{name}_s{s}@{rate:.0f}Hz") for s in seeds]
    val = [synthetic_recording(seconds, rate, seed=s, name=f"{name}_s{s}@{rate:.0f}Hz") for s in val_seeds]
    n = max(r.n for r in recs + val)
    seg = seg_len or int(-(-n // CHUNK) * CHUNK)  # one window per recording: the exact loss
    return CorpusPart(name, rate, recs, val, seg)


def _pd(part, weight, dtype):
    recs = [*part.train, *part.val]
    length = max(r.n for r in recs)
    cfg = FilterConfig.shipped().replace(dtype="float64").for_rate(part.rate_hz)
    tr = make_data(part.train, part.seg_len, dtype=dtype, length=length)
    va = make_data(part.val, part.seg_len, dtype=dtype, length=length) if part.val else None
    return PartData(part.name, tr, va, cfg, part.seg_len, weight)


@pytest.fixture(scope="module")
def two_parts(x64):
    a = _part(50.0, (0, 1), "A", val_seeds=(5,))
    b = _part(100.0, (2,), "B", val_seeds=(6,))
    return a, b, [_pd(a, 1.0, jnp.float64), _pd(b, 3.0, jnp.float64)]


def _trainer(parts, **kw):
    s = TrainSettings(chunk=CHUNK, **({"steps": 2, "eval_every": 1, "patience": 10} | kw))
    return CorpusTrainer(FilterParams.default(jnp.float64), FREE, parts, SPEC, s)


def test_loss_is_the_weighted_mean_of_independent_part_losses(two_parts):
    _, _, parts = two_parts
    tr = _trainer(parts)
    assert tr.parts[0].config.samples_per_correction == 2 and tr.parts[1].config.samples_per_correction == 4
    theta = tr.theta0()
    theta["filter"]["gyr_noise"] = theta["filter"]["gyr_noise"] + 0.3
    _, starts = tr.evaluate(theta)
    total, _, _, per = tr.loss_grad(theta, 1, starts)
    # independently: the whole-recording loss of each part (one window per recording, so the
    # truncated window loss is the exact one), combined with weights 1 : 3
    p = FREE.merge(theta, FilterParams.default(jnp.float64), None)[0]
    ind = [float(dataset_loss(p, pd.config, None, pd.train, SPEC, CHUNK)[0]) for pd in parts]
    np.testing.assert_allclose(per, ind, rtol=1e-9)
    np.testing.assert_allclose(total, (1.0 * ind[0] + 3.0 * ind[1]) / 4.0, rtol=1e-9)
    assert abs(ind[0] - ind[1]) > 1e-4  # the weights matter
    # relative: each part divided by its exact loss at θ₀, so the loss at θ₀ is exactly 1
    rows0, starts0 = tr.evaluate(tr.theta0())
    tr.set_scales(rows0)
    rel0 = tr.loss_grad(tr.theta0(), 1, starts0)[0]
    np.testing.assert_allclose(rel0, 1.0, rtol=1e-6)
    rel = tr.loss_grad(theta, 1, starts)[0]
    np.testing.assert_allclose(rel, (1.0 * ind[0] / tr.scale[0] + 3.0 * ind[1] / tr.scale[1]) / 4.0, rtol=1e-9)


def _check_central_differences(tr, theta, starts, g, names=("gyr_noise", "acc_noise"), h=1e-5):
    """The analytic gradient ``g`` of ``tr.loss_grad`` at ``theta`` against central differences."""
    for name in names:
        def at(d):
            th = jax.tree.map(lambda a: a, theta)
            th["filter"] = dict(theta["filter"], **{name: theta["filter"][name] + d})
            return tr.loss_grad(th, 1, starts)[0]

        fd = (at(h) - at(-h)) / (2 * h)
        an = float(g["filter"][name])
        assert abs(an) > 1e-6, name
        np.testing.assert_allclose(an, fd, rtol=2e-3, atol=1e-9, err_msg=name)


def test_gradient_matches_central_differences(two_parts):
    _, _, parts = two_parts
    tr = _trainer(parts)
    theta = tr.theta0()
    _, starts = tr.evaluate(theta)
    _, g, _, _ = tr.loss_grad(theta, 1, starts)
    _check_central_differences(tr, theta, starts, g)


def test_early_stopping_keeps_the_best_validation_parameters(two_parts):
    _, _, parts = two_parts
    # a large rate: some evaluations get worse; the kept θ is the one of the lowest validation loss
    res = _trainer(parts, steps=4, lr=0.8, eval_every=1, patience=2, lr_final=1.0).fit()
    sels = [h["sel"] for h in res.history]
    best = int(np.argmin(sels))
    assert res.best_step == res.history[best]["step"]
    tr = _trainer(parts)
    p = tr.params_of(res.theta)
    for n, v in res.history[best]["params"].items():
        assert float(p.value(n)) == pytest.approx(v, rel=1e-12)
    assert all(h["val"] is not None for h in res.history)  # selection on validation, not training
    # no improvement at all (lr 0): stops after `patience` evaluations, keeps the start values
    res0 = _trainer(parts, steps=10, lr=0.0, eval_every=1, patience=2).fit()
    assert res0.stopped_early and res0.steps_done == 2 and res0.best_step == 0
    for n in FREE.filter:
        assert float(tr.params_of(res0.theta).value(n)) == pytest.approx(float(FilterParams.default().value(n)), rel=1e-6)


def _worst_trainer(parts, **kw):
    s = TrainSettings(chunk=CHUNK, **({"steps": 2, "eval_every": 1, "patience": 10} | kw))
    return CorpusTrainer(FilterParams.default(jnp.float64), FREE, parts, SPEC, s, relative=True, reduce="worst",
                         temperature=0.05)


def test_worst_part_loss_is_the_smooth_maximum_and_its_gradient_matches(two_parts):
    _, _, parts = two_parts
    tr = _worst_trainer(parts)
    rows0, starts0 = tr.evaluate(tr.theta0())
    tr.set_scales(rows0)
    theta = tr.theta0()
    theta["filter"]["gyr_noise"] = theta["filter"]["gyr_noise"] + 0.3
    _, starts = tr.evaluate(theta)
    total, g, _, per = tr.loss_grad(theta, 1, starts)
    # independently: τ log Σ w_p exp(r_p / τ), r_p the relative change of part p, w = 1/4, 3/4
    r = np.asarray(per) / tr.scale
    w = np.array([0.25, 0.75])
    np.testing.assert_allclose(total, 0.05 * np.log(np.sum(w * np.exp(r / 0.05))), rtol=1e-9)
    assert max(r) - 0.05 < total < max(r) + 1e-12  # within τ of the worst part (weights ≤ 1)
    _check_central_differences(tr, theta, starts, g)
    with pytest.raises(ValueError, match="relative"):
        CorpusTrainer(FilterParams.default(jnp.float64), FREE, parts, SPEC, TrainSettings(chunk=CHUNK), reduce="worst")


def test_worst_part_selection_never_keeps_a_set_worse_on_any_part(two_parts):
    _, _, parts = two_parts
    res = _worst_trainer(parts, steps=4, lr=0.8, eval_every=1, patience=4, lr_final=1.0).fit()
    h0 = res.history[0]
    assert h0["sel"] == pytest.approx(1.0, rel=1e-9)  # θ₀: every part at its own start value
    best = next(h for h in res.history if h["step"] == res.best_step)
    c = _worst_trainer(parts).comp  # the judged component (total RMSE here)
    for name, part in best["parts"].items():  # the kept set is not worse on any part's validation
        assert part["val_rmse"][c] <= h0["parts"][name]["val_rmse"][c] * (1 + 1e-9), name
    # the selection value is the worst part's relative validation change
    tr = _worst_trainer(parts)
    rows0, _ = tr.evaluate(tr.theta0())
    tr.set_scales(rows0)
    rows, _ = tr.evaluate(res.theta)
    rel = [r[3] / v for r, v in zip(rows, tr.val_scale)]
    assert tr._selection(rows)[0] == pytest.approx(max(rel), rel=1e-12)
    assert any(h["sel"] > 1.0 for h in res.history[1:]) or res.best_step > 0  # the run explored


def test_margin_adds_each_parts_standard_error_over_its_recordings(x64):
    """``margin = z``: the selection value is max_p (rel_p + z SE_p), SE_p the ratio estimator's
    standard error over part p's validation recordings, computed here independently; θ₀ scores 1."""
    from acs_jax.tune.train import recording_values

    a = _part(50.0, (0,), "A", val_seeds=(5, 7))
    b = _part(100.0, (2,), "B", val_seeds=(6, 8, 9))
    parts = [_pd(a, 1.0, jnp.float64), _pd(b, 3.0, jnp.float64)]
    s = TrainSettings(chunk=CHUNK, steps=2, eval_every=1, patience=10)
    tr = CorpusTrainer(FilterParams.default(jnp.float64), FREE, parts, SPEC, s, relative=True, reduce="worst",
                       temperature=0.05, margin=1.5)
    rows0, _ = tr.evaluate(tr.theta0())
    tr.set_scales(rows0)
    assert tr._selection(rows0)[0] == pytest.approx(1.0, rel=1e-12)  # no change, no spread
    theta = tr.theta0()
    theta["filter"]["gyr_noise"] = theta["filter"]["gyr_noise"] + 0.3
    rows, _ = tr.evaluate(theta)
    want = []
    for r, r0 in zip(rows, rows0):
        s1, s0 = recording_values(r[2], SPEC), recording_values(r0[2], SPEC)
        rel = s1.mean() / s0.mean()
        k = len(s1)
        se = np.std(s1 - rel * s0, ddof=1) / np.sqrt(k) / s0.mean()
        assert k in (2, 3) and se > 1e-6  # a spread to add
        want.append(rel + 1.5 * se)
    assert tr._selection(rows)[0] == pytest.approx(max(want), rel=1e-9)
    no_margin = _worst_trainer(parts)
    no_margin.set_scales(rows0)
    assert tr._selection(rows)[0] >= no_margin._selection(rows)[0]
    with pytest.raises(ValueError, match="margin"):
        CorpusTrainer(FilterParams.default(jnp.float64), FREE, parts, SPEC, s, relative=True, reduce="mean", margin=1.0)


def test_held_out_group_never_enters_training(two_parts, x64):
    a, b, _ = two_parts
    c = _part(50.0, (7,), "C", val_seeds=(8,))
    groups = {"A": [a], "B": [b], "C": [c]}
    for held in ("A", "B", "C"):
        parts = training_parts(groups, held)
        tr = _trainer([part_data(p, FilterConfig.shipped().replace(dtype="float64")) for p in parts])
        seen = {n for t in tr.trainers for n in (*t.train.names, *(t.val.names if t.val is not None else ()))}
        held_names = {r.name for p in groups[held] for r in (*p.train, *p.val)}
        assert seen and not (seen & held_names)
        assert seen == {r.name for g, ps in groups.items() if g != held for p in ps for r in (*p.train, *p.val)}
    assert len(training_parts(groups, None)) == 3
    with pytest.raises(KeyError):
        training_parts(groups, "D")


def test_split_by_source_keeps_rates_together():
    recs = [synthetic_recording(2.0, 50.0, seed=s, name=f"t{s}") for s in range(8)]
    recs += [r.replace(name=f"{r.name}@25Hz") for r in recs]
    tr, va = split_sources(recs, every=4)
    assert len(va) == 4 and len(tr) == 12
    assert not ({source_of(r.name) for r in tr} & {source_of(r.name) for r in va})


def test_sim_training_seeds_are_not_the_benchmarks():
    from acs_jax.sim.disturbances import disturbance_recordings
    from acs_jax.tune.corpus import TRAIN_SEEDS

    assert not set(TRAIN_SEEDS) & {0, 1, 2}
    bench = disturbance_recordings((0,), (50.0,), 8.0, ("field_step",))[0][0]
    train = disturbance_recordings(TRAIN_SEEDS[:1], (50.0,), 8.0, ("field_step",))[0][0]
    assert bench.name != train.name
    assert np.max(np.abs(bench.gyr - train.gyr)) > 0.1  # another motion and another unit


def _qmul(p, q):
    from acs_jax.tune.corpus import _qmul as m

    return m(np.asarray(p, float), np.asarray(q, float))


def test_align_reference_undoes_a_constant_misalignment():
    rec = synthetic_recording(20.0, 50.0, seed=3)
    q = rec.quat_ref
    E = np.array([np.cos(0.6), 0, 0, np.sin(0.6)])  # 69° about the vertical
    ax = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    S = np.concatenate([[np.cos(0.04)], np.sin(0.04) * ax])  # 4.6° mounting
    Sc = S * np.array([1, -1, -1, -1])
    robot = _qmul(_qmul(np.broadcast_to(E, q.shape), q), np.broadcast_to(Sc, q.shape))  # q_ref = E q S⁻¹
    out = align_reference(rec.replace(quat_ref=robot), q)
    dots = np.abs(np.sum(out.quat_ref * q, axis=1))
    assert np.min(dots) > 1 - 1e-9
    np.testing.assert_allclose(np.abs(out.extras["align_E"] @ E), 1.0, atol=1e-9)


def test_broad_type_sorts_trials_into_the_issue_group_types():
    """``--groups fine`` holds out BROAD by group type: the undisturbed trials by motion, every
    disturbance kind together (BROAD has one tapping and one vibration trial)."""
    from acs_jax.tune.corpus import BROAD_TYPES, broad_type

    names = {"01_undisturbed_slow_rotation_A": "rotation", "09_undisturbed_fast_rotation_with_breaks_B": "rotation",
             "10_undisturbed_slow_translation_A": "translation", "18_undisturbed_fast_translation_with_breaks_B": "translation",
             "24_disturbed_tapping_A": "disturbed", "26_disturbed_phone_vibration_A": "disturbed",
             "29_disturbed_stationary_magnet_B": "disturbed", "35_disturbed_attached_magnet_4cm@95Hz": "disturbed"}
    assert {n: broad_type(n) for n in names} == names
    assert set(names.values()) == set(BROAD_TYPES)
