"""``acs-jax tune`` end to end on tiny synthetic recordings: it improves the loss, writes a
readable parameter file and plots, and a run resumed from a checkpoint ends exactly where an
uninterrupted run ends."""

from __future__ import annotations

import numpy as np
import pytest

from acs_jax.cli.main import main
from acs_jax.config import read_toml
from acs_jax.filter.files import load_filter, load_filter_params
from acs_jax.io.npz import save_npz
from acs_jax.tune import runner
from acs_jax.tune.config import load_tune_config
from acs_jax.tune.synthetic import synthetic_recording

CONFIG = """
[data]
recordings = ["rec_*.npz"]
loader = "npz"
val_fraction = 0.34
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
checkpoint_every = 3
segments_per_step = 6
seed = 1
[loss]
w_total = 0.0
w_inclination = 1.0
[optimizer]
lr = 0.2
"""


@pytest.fixture(scope="module")
def cfg_path(tmp_path_factory):
    d = tmp_path_factory.mktemp("tune")
    for k in range(3):
        rec = synthetic_recording(seconds=10.0, seed=10 + k, gyr_bias=(0.0, 0.0, 0.0), acc_std=0.3, name=f"rec_{k}")
        save_npz(rec, d / f"rec_{k}.npz")
    (d / "tiny.toml").write_text(CONFIG)
    return d / "tiny.toml"


def test_tune_cli_improves_and_resume_matches(cfg_path, tmp_path):
    d = cfg_path.parent
    out_a = tmp_path / "a.toml"
    rc = main(["tune", "--config", str(cfg_path), "--out", str(out_a), "--checkpoint", str(tmp_path / "a.npz"),
               "--plot", str(tmp_path / "plots"), "--quiet", "--json", str(tmp_path / "a.json")])
    assert rc == 0
    meta = read_toml(out_a)["tuning"]
    assert meta["steps_done"] == 6 and meta["mode"] == "6D"
    p = load_filter_params(out_a)
    assert abs(p.values()["acc_noise"] - 0.2) > 1e-3  # moved from its start value
    # the structure it was tuned for: default.toml's schedule (at the recordings' 100 Hz), 6-axis
    # from [tune] use_mag = false
    from acs_jax.config import CONFIG_DIR

    tuned, start = load_filter(out_a)[1], load_filter(CONFIG_DIR / "default.toml")[1]
    assert tuned.use_mag is False and tuned.dtype == start.dtype
    assert tuned.for_rate(100.0).correct_every == start.for_rate(100.0).correct_every
    import json

    hist = json.loads((tmp_path / "a.json").read_text())["history"]
    assert hist[-1]["train_rmse"][2] < hist[0]["train_rmse"][2]  # inclination RMSE improved
    assert (tmp_path / "plots" / "loss.png").stat().st_size > 1000
    assert (tmp_path / "plots" / "params.png").stat().st_size > 1000

    # interrupted after 3 steps (checkpoint), then resumed through the CLI
    cfg = load_tune_config(cfg_path)
    runner.tune(cfg, checkpoint=tmp_path / "b.npz", stop_at=3)
    out_b = tmp_path / "b.toml"
    rc = main(["tune", "--config", str(cfg_path), "--out", str(out_b), "--resume", str(tmp_path / "b.npz"), "--quiet"])
    assert rc == 0
    a, b = read_toml(out_a), read_toml(out_b)
    assert a["filter"] == b["filter"] and a["config"] == b["config"]
    assert read_toml(out_b)["tuning"]["steps_done"] == 6


def test_tune_cli_errors_are_one_line(cfg_path, tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(CONFIG.replace('free = ["acc_noise", "gyr_noise"]', 'free = ["acc_noize"]'))
    assert main(["tune", "--config", str(bad), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bad.toml" in err[0] and "acc_noize" in err[0]
    missing = tmp_path / "none.toml"
    missing.write_text(CONFIG.replace("rec_*.npz", "nothing_*.npz"))
    assert main(["tune", "--config", str(missing), "--quiet"]) == 2
    assert "match no file" in capsys.readouterr().err
