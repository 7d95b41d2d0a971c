"""acs_jax.batch.data.Batch — the one padded batch type: its views agree with the filter's
own per-recording conversion (``to_inputs``), its masks with the recordings', its length
buckets with a brute-force search, and padded lanes carry nothing."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from acs_jax.batch.data import buckets, make_batch
from acs_jax.filter import FilterConfig, to_inputs
from acs_jax.recording import RecordingError
from batch_synth import synth


@pytest.fixture(scope="module")
def recs():
    a, b, c = synth(120, 0), synth(80, 1), synth(100, 2)
    b = b.replace(mag=None, quat_ref=None, eval_mask=None)  # no magnetometer, no reference
    q = c.quat_ref.copy()
    q[10:20] = np.nan  # missing reference rows
    return [a, b, c.replace(quat_ref=q)]


def test_batch_major_inputs_equal_to_inputs(recs):
    b = make_batch(recs)
    assert (b.T, b.R) == (120, 3) and b.n_samples == 300
    x = b.inputs()
    for j, r in enumerate(recs):
        want = to_inputs(r, length=b.T)
        for f in ("gyr", "acc", "mag", "temp", "dt", "valid"):
            np.testing.assert_array_equal(np.asarray(getattr(x, f))[j], np.asarray(getattr(want, f)), err_msg=f)
    assert list(b.has_mag) == [True, False, True] and list(b.has_ref) == [True, False, True]


def test_masks_and_reference(recs):
    b = make_batch(recs)
    a, _, c = recs
    np.testing.assert_array_equal(b.mask[:120, 0], a.eval_mask)
    assert not b.mask[:, 1].any()  # no reference: nothing evaluated
    want = c.eval_mask & np.all(np.isfinite(c.quat_ref), axis=1)
    np.testing.assert_array_equal(b.mask[:100, 2], want)
    assert not b.mask[100:, 2].any() and not b.valid[100:, 2].any()
    ref = b.reference(missing="identity")
    q = np.asarray(ref.quat)
    assert np.all(np.isfinite(q)) and np.array_equal(q[1, 5], [1, 0, 0, 0])
    m = a.eval_mask  # identity where not evaluated, the reference where evaluated
    np.testing.assert_allclose(q[0, :120][m], a.quat_ref.astype(np.float32)[m])
    assert np.all(q[0, :120][~m] == [1, 0, 0, 0]) and (~m).any()
    assert np.isnan(np.asarray(b.reference().quat)[2, 15]).all()


def test_time_major_chunk_padded_past_the_end(recs):
    b = make_batch(recs)
    inp, ref = b.chunk(96, 32)
    assert inp.gyr.shape == (32, 3, 3) and ref.quat.shape == (32, 3, 4)
    np.testing.assert_array_equal(inp.gyr[:24], b.gyr[96:120])
    assert not inp.valid[24:].any() and not ref.mask[24:].any()
    assert np.all(inp.temp[24:] == 25.0) and np.all(inp.dt[24:] == b.dt[-1])


def test_pad_recordings_adds_empty_lanes(recs):
    b = make_batch(recs).pad_recordings(5)
    assert b.R == 5 and b.n_samples == 300 and b.names[3:] == ("", "")
    assert not b.valid[:, 3:].any() and not b.mask[:, 3:].any()
    with pytest.raises(ValueError):
        b.pad_recordings(4)


def test_length_and_multiple(recs):
    assert make_batch(recs, multiple=64).T == 128
    with pytest.raises(RecordingError, match="do not fit"):
        make_batch(recs, length=100)


def test_buckets_are_optimal_against_brute_force():
    rng = np.random.default_rng(3)
    lengths = [int(v) for v in rng.integers(100, 5000, 7)]
    C = 1500

    def cost(groups):
        return sum(C + len(g) * max(lengths[i] for i in g) for g in groups)

    got = buckets(lengths, compile_cost=C)
    assert sorted(i for _, g in got for i in g) == list(range(7))
    assert all(L == max(lengths[i] for i in g) for L, g in got)
    # every partition of the sorted lengths into contiguous groups
    order = list(np.argsort(lengths, kind="stable"))
    best = min(cost([order[a:b] for a, b in zip((0,) + cuts, cuts + (7,))])
               for k in range(7) for cuts in itertools.combinations(range(1, 7), k))
    assert cost([g for _, g in got]) == best
    assert buckets(lengths, compile_cost=0) == sorted(((L, [i]) for i, L in enumerate(lengths)))
    assert len(buckets(lengths, compile_cost=10**9)) == 1


def test_resolve_schedule_in_hz(recs):
    b = make_batch(recs)  # 100 Hz
    assert b.resolve(FilterConfig(correct_every=None, correction_hz=20.0)).correct_every == 5
    assert b.resolve(FilterConfig(correct_every=3)).correct_every == 3
    fast = synth(100, 4, fs=200.0)
    with pytest.raises(ValueError, match="one batch runs one schedule"):
        make_batch(recs + [fast]).resolve(FilterConfig(correct_every=None, correction_hz=20.0))
