"""``acs-jax sweep`` end to end: synthetic recordings (always) and two BROAD excerpts
(when the data is present); the JSON's numbers are checked against direct runs."""

from __future__ import annotations

import json

import numpy as np
import pytest

from acs_jax.cli.main import main
from acs_jax.filter import FilterConfig, FilterParams
from acs_jax.io.npz import save_npz
from batch_synth import synth
from conftest import data_root, needs_data
from test_batch_runs import CHUNK, LENGTHS, SWEEP_VALUES, T, direct_metric, single_q

BROAD = ("broad/02_undisturbed_slow_rotation_B.hdf5", "broad/01_undisturbed_slow_rotation_A.mat")


# the sweep without --params runs the shipped structure: the schedule in Hz, resolved for the data
SHIPPED = FilterConfig.shipped()


def test_sweep_cli_synthetic(tmp_path, capsys):
    recs = [synth(n, seed) for seed, n in enumerate(LENGTHS)]
    for r in recs:
        save_npz(r, tmp_path / f"{r.name}.npz")
    cfg = tmp_path / "sweep.toml"
    lo, hi = SWEEP_VALUES
    cfg.write_text(f'[sweep]\nrecordings = ["*.npz"]\nparam = ["acc_noise={lo}:{hi}:2"]\nlog = true\nchunk = {CHUNK}\n'
                   'out = "sweep.json"\n')
    # recordings relative to the config file; --plot from the command line
    import os
    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        rc = main(["sweep", "--config", str(cfg), "--plot", str(tmp_path / "sweep.png")])
    finally:
        os.chdir(cwd)
    assert rc == 0
    doc = json.loads((tmp_path / "sweep.json").read_text())
    assert doc["grid"]["acc_noise"] == pytest.approx(list(SWEEP_VALUES))
    rmse = np.asarray(doc["rmse_deg"])
    assert rmse.shape == (2, 3, 3)
    np.testing.assert_allclose(np.asarray(doc["mean_deg"]), rmse.mean(axis=1))
    best = int(np.argmin(rmse.mean(axis=1)[:, 0]))
    assert doc["best"]["index"] == best
    # one pair against a direct run
    names = doc["recordings"]
    j = names.index("synth2")
    want = direct_metric(single_q(FilterParams.default().replace(acc_noise=SWEEP_VALUES[1]), recs[2], config=SHIPPED.for_dt(recs[2].dt)), recs[2])
    np.testing.assert_allclose(rmse[1, j], want, rtol=2e-4, atol=1e-5)
    assert (tmp_path / "sweep.png").stat().st_size > 1000
    assert "best (total) acc_noise=" in capsys.readouterr().out


def test_sweep_cli_errors(tmp_path, capsys):
    assert main(["sweep", "--param", "nope=1:2:3", "--recordings", str(tmp_path / "none*.npz"), "--out", str(tmp_path / "o.json")]) == 2
    assert "no recordings match" in capsys.readouterr().err
    save_npz(synth(50, 0), tmp_path / "a.npz")
    assert main(["sweep", "--param", "nope=1:2:3", "--recordings", str(tmp_path / "a.npz"), "--out", str(tmp_path / "o.json")]) == 2
    assert "no parameter 'nope'" in capsys.readouterr().err
    assert main(["sweep", "--param", "acc_noise=1:2", "--recordings", str(tmp_path / "a.npz"), "--out", str(tmp_path / "o.json")]) == 2
    assert "expected NAME=START:STOP:NUM" in capsys.readouterr().err
    # correct_every is static (FilterConfig): the error says to run one sweep per value
    assert main(["sweep", "--param", "correct_every=1:12:3", "--recordings", str(tmp_path / "a.npz"), "--out",
                 str(tmp_path / "o.json")]) == 2
    assert "one sweep per value" in capsys.readouterr().err
    assert not (tmp_path / "o.json").exists()


@needs_data(*BROAD)
def test_sweep_cli_broad_excerpts(tmp_path):
    from acs_jax.io.broad import load_broad

    # three excerpts (rest, then movement; ≤ T samples) of the two trials: R = 3 as in the
    # other tests, so the compiled kernels are reused
    recs = []
    for k, rel in enumerate(BROAD + BROAD[:1]):
        r = load_broad(data_root() / rel)
        m = np.flatnonzero(r.eval_mask)[0] + (3000 if k == 2 else 0)
        ex = r.slice(m - 400, m + 500).replace(name=f"{r.name}_{k}")
        recs.append(ex)
        save_npz(ex, tmp_path / f"{ex.name}.npz")
    assert all(r.n <= T for r in recs) and all(r.eval_mask.any() for r in recs)
    out = tmp_path / "s.json"
    rc = main(["sweep", "--recordings", str(tmp_path / "*.npz"), "--param", "acc_noise=0.05:0.5:2", "--log",
               "--chunk", str(CHUNK), "--out", str(out)])
    assert rc == 0
    doc = json.loads(out.read_text())
    rmse = np.asarray(doc["rmse_deg"])
    for j, name in enumerate(doc["recordings"]):
        r = next(x for x in recs if x.name == name)
        want = direct_metric(single_q(FilterParams.default().replace(acc_noise=0.05), r, config=SHIPPED.for_dt(r.dt)), r)  # grid point 0
        np.testing.assert_allclose(rmse[0, j], want, rtol=2e-4, atol=1e-4)
        assert 0.01 < want[0] < 90


def test_sweep_cli_reads_csv_and_applies_calib(tmp_path):
    """A CSV recording (read through io.load_recording, as evaluate reads it) with --calib:
    the swept metric equals a direct single run with that calibration, and the calibration
    really changes it."""
    import dataclasses

    import jax.numpy as jnp

    from acs_jax.calibration.io import save_calibration
    from acs_jax.calibration.model import Calibration
    from acs_jax.io import load_recording
    from acs_jax.io.csv import save_csv

    r = synth(LENGTHS[0], 0)
    save_csv(r, tmp_path / "a.csv")
    r2 = load_recording(tmp_path / "a.csv")
    cal = dataclasses.replace(Calibration.identity(), gyr_b=jnp.asarray([0.02, -0.01, 0.015], jnp.float32))
    save_calibration(tmp_path / "cal.toml", cal)
    out = tmp_path / "s.json"
    rc = main(["sweep", "--recordings", str(tmp_path / "a.csv"), "--calib", str(tmp_path / "cal.toml"),
               "--param", f"acc_noise={SWEEP_VALUES[0]}:{SWEEP_VALUES[1]}:2", "--log", "--chunk", str(CHUNK),
               "--out", str(out)])
    assert rc == 0
    doc = json.loads(out.read_text())
    rmse = np.asarray(doc["rmse_deg"])
    p = FilterParams.default().replace(acc_noise=SWEEP_VALUES[1])
    want = direct_metric(single_q(p, r2, config=SHIPPED.for_dt(r2.dt), calib=cal), r2)
    np.testing.assert_allclose(rmse[1, 0], want, rtol=2e-4, atol=1e-5)
    plain = direct_metric(single_q(p, r2, config=SHIPPED.for_dt(r2.dt)), r2)
    assert np.abs(plain - want).max() > 1e-3
    assert doc["calib"].endswith("cal.toml") and doc["config"]["correct_every"] == SHIPPED.for_dt(r2.dt).correct_every
