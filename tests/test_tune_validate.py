"""``acs-jax tune --validate FILES`` and the prior: validation recordings the tuning never
trains on are reported beside the training figures and choose the step kept; a warning says
when validation got worse; ``[tune] prior_weight`` pulls the fit towards the start values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from acs_jax.cli.main import main
from acs_jax.config import read_toml
from acs_jax.io.npz import save_npz
from acs_jax.tune.synthetic import synthetic_recording
from acs_jax.tune.train import TrainResult, prior_penalty
from acs_jax.tune.runner import validation_warnings

CONFIG = """
[data]
recordings = ["rec_*.npz"]
[filter_init]
file = "default.toml"
acc_noise = 0.2
[tune]
free = ["acc_noise", "gyr_noise"]
use_mag = false
seg_len = 256
chunk = 32
steps = 6
eval_every = 3
segments_per_step = 6
seed = 1
prior_weight = {prior}
[loss]
w_total = 0.0
w_inclination = 1.0
[optimizer]
lr = 0.2
"""


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("tunev")
    for k in range(2):
        save_npz(synthetic_recording(seconds=10.0, seed=20 + k, gyr_bias=(0.0, 0.0, 0.0), acc_std=0.3, name=f"rec_{k}"),
                 d / f"rec_{k}.npz")
    save_npz(synthetic_recording(seconds=10.0, seed=99, gyr_bias=(0.0, 0.0, 0.0), acc_std=0.3, name="held"),
             d / "held.npz")
    return d


def _cfg(d, prior):
    p = d / f"tiny_{prior}.toml"
    p.write_text(CONFIG.format(prior=prior))
    return p


def test_prior_penalty_is_the_squared_distance():
    th = {"filter": {"a": np.float32(1.0), "b": np.float32(-2.0)}}
    th0 = {"filter": {"a": np.float32(0.5), "b": np.float32(0.0)}}
    assert math.isclose(float(prior_penalty(th, th0, 3.0)), 3.0 * (0.25 + 4.0), rel_tol=1e-6)
    assert prior_penalty(th, th0, 0.0) == 0.0


def test_validate_reports_train_and_validation(data_dir, tmp_path, capsys):
    out = tmp_path / "t.toml"
    rc = main(["tune", "--config", str(_cfg(data_dir, 0.0)), "--out", str(out), "--quiet",
               "--validate", str(data_dir / "held.npz")])
    assert rc == 0
    text = capsys.readouterr().out
    assert "validation" in text and "train" in text
    meta = read_toml(out)["tuning"]
    assert "val_rmse_inclination_deg" in meta and meta["val_recordings"] == ["held"]
    # the kept step is chosen on the validation set: never worse there than the start
    line = next(x for x in text.splitlines() if x.startswith("inclination RMSE  train"))
    v_start = float(line.split("validation ")[1].split("°")[0])
    assert meta["val_rmse_inclination_deg"] <= v_start + 1e-3


def test_a_strong_prior_keeps_the_start_values(data_dir, tmp_path):
    free_out = tmp_path / "free.toml"
    held_out = tmp_path / "held.toml"
    assert main(["tune", "--config", str(_cfg(data_dir, 0.0)), "--out", str(free_out), "--quiet"]) == 0
    assert main(["tune", "--config", str(_cfg(data_dir, 1e4)), "--out", str(held_out), "--quiet"]) == 0
    start = 0.2
    free = read_toml(free_out)["filter"]["acc_noise"]
    held = read_toml(held_out)["filter"]["acc_noise"]
    assert abs(math.log(free / start)) > 0.05  # the data moves it ...
    assert abs(math.log(held / start)) < 0.2 * abs(math.log(free / start))  # ... the prior holds it
    assert read_toml(held_out)["tuning"]["prior_weight"] == 1e4


def test_validation_warnings():
    def h(step, val, sel):
        return {"step": step, "val_rmse": [0.0, 0.0, val], "train_rmse": [0.0, 0.0, 1.0], "sel": sel}

    worse = TrainResult(theta={}, history=[h(0, 1.0, 1.0), h(3, 0.9, 0.9), h(6, 1.2, 1.2)], stopped_early=True)
    w = validation_warnings(worse, 2)
    assert any("got worse" in x for x in w) and any("stopped early" in x for x in w)
    none = TrainResult(theta={}, history=[h(0, 1.0, 1.0), h(3, 1.1, 1.1)])
    assert any("start values are kept" in x for x in validation_warnings(none, 2))
    good = TrainResult(theta={}, history=[h(0, 1.0, 1.0), h(3, 0.8, 0.8)])
    assert validation_warnings(good, 2) == []
