"""Every TOML file shipped in configs/ loads with the reader of its kind, and the parameter
files keep their values inside the valid sets the filter needs."""

from pathlib import Path

import numpy as np
import pytest

from acs_jax.config import CONFIG_DIR, read_toml

from acs_jax.filter.files import load_filter, load_filter_params
from acs_jax.filter import FilterConfig, FilterParams

ALL = sorted(CONFIG_DIR.rglob("*.toml"))


def kind(path: Path) -> str:
    if path.parent.name == "sensors":
        return "sensor"
    if path.parent.name == "formats":
        return "format"
    d = read_toml(path)
    if "tune" in d:
        return "tune"
    if "filter" in d:
        return "filter"
    return "unknown"


def test_configs_exist():
    names = {p.relative_to(CONFIG_DIR).as_posix() for p in ALL}
    for required in ("default.toml", "default_6d.toml", "broad.toml", "broad_6d.toml", "tuned_broad.toml", "tuned_broad_6d.toml",
                     "hexapod_sim.toml", "paper_nesl.toml", "sensors/nesl_ars.toml", "formats/fusion_xio.toml"):
        assert required in names


@pytest.mark.parametrize("path", ALL, ids=[p.relative_to(CONFIG_DIR).as_posix() for p in ALL])
def test_every_config_loads(path):
    k = kind(path)
    assert k != "unknown", f"{path}: no reader knows this file"
    if k == "filter":
        p, cfg = load_filter(path)
        # the [config] table (structure) is read as written; absent keys take the defaults
        table = read_toml(path).get("config", {})
        for key, v in table.items():
            assert getattr(cfg, key) == v, key
        if "correction_hz" in table and "correct_every" not in table:  # a schedule in Hz, resolved per recording
            assert cfg.correct_every is None
            assert cfg.for_rate(286.0).correct_every == max(1, round(286.0 / table["correction_hz"]))
        elif "correct_every" not in table:
            assert cfg.correct_every == FilterConfig().correct_every
        assert p.dtype == np.dtype(cfg.dtype)
        vals = p.values()
        assert set(vals) == set(FilterParams.names())
        assert all(np.isfinite(v) for v in vals.values())
        # round trip through the constrained storage
        again = FilterParams.from_values(vals)
        for n in FilterParams.names():
            assert abs(again.values()[n] - vals[n]) <= 1e-5 * max(1.0, abs(vals[n]))
    elif k == "tune":
        from acs_jax.tune.config import load_tune_config

        cfg = load_tune_config(path)
        assert cfg is not None
    elif k == "sensor":
        from acs_jax.sim.sensor_spec import load_sensor_preset

        spec = load_sensor_preset(path)
        assert spec is not None
    elif k == "format":
        from acs_jax.io.csv import read_mapping

        assert read_mapping(path) is not None


def test_default_toml_equals_the_documented_defaults():
    p, cfg = load_filter(CONFIG_DIR / "default.toml")
    assert p.values() == FilterParams.default().values()
    # the default schedule is set in time (24 Hz): every 12th sample at BROAD's 286 Hz, as
    # FilterConfig()'s correct_every, and every 2nd at 48 Hz
    assert cfg.correct_every is None and cfg.correction_hz == 24.0
    assert cfg.for_rate(286.0) == FilterConfig(correction_hz=24.0)
    assert cfg.for_rate(286.0).correct_every == FilterConfig().correct_every == 12
    assert cfg.for_rate(48.0).correct_every == 2
    assert cfg.replace(correct_every=12, correction_hz=None) == FilterConfig()


def test_shipped_parameter_files_keep_their_schedule():
    # the paper's per-sample filter; the tuned sets at BROAD's 286 Hz (tuned with corrections every 12th sample)
    assert load_filter(CONFIG_DIR / "paper_nesl.toml")[1].correct_every == 1
    for name in ("tuned_broad.toml", "tuned_broad_6d.toml"):
        assert load_filter(CONFIG_DIR / name)[1].for_rate(286.0).correct_every == 12


def test_invalid_parameter_values_are_refused(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[filter]\nacc_noise = -1.0\n")
    with pytest.raises(ValueError, match="acc_noise must be > 0"):
        load_filter_params(bad)
    bad.write_text("[filter]\nno_such = 1.0\n")
    with pytest.raises(ValueError, match="unknown parameter"):
        load_filter_params(bad)
    bad.write_text("[filter]\n[config]\ncorrect_every = 1.5\n")
    with pytest.raises(ValueError, match=r"bad\.toml: .*correct_every must be a whole number"):
        load_filter(bad)
    bad.write_text("[filter]\n[config]\ndtype = \"float16\"\n")
    with pytest.raises(ValueError, match=r"bad\.toml: .*dtype"):
        load_filter(bad)
