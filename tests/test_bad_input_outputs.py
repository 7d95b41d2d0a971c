"""Issue 16, outputs: --out over an input (D1), Ctrl-C (D2), OS errors as one line (D10-D13)."""

from __future__ import annotations

import errno
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from acs_jax.cli.main import main
from conftest import FIXTURES, REPO

FIX = FIXTURES / "broad_02_excerpt.csv"


def _run(argv):
    return main([str(a) for a in argv])


def _err_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if "error" in ln]
    assert len(lines) == 1, err
    return lines[0]


@pytest.fixture
def rec_csv(tmp_path):
    p = tmp_path / "rec.csv"
    p.write_bytes(FIX.read_bytes())
    return p


# ----------------------------------------------------------------------------- D1
def test_out_equal_to_input_is_refused(rec_csv, capsys):
    before = rec_csv.read_bytes()
    assert _run(["estimate", rec_csv, "--out", rec_csv]) == 2
    assert "refusing to overwrite an input" in _err_line(capsys)
    assert rec_csv.read_bytes() == before


def test_out_hard_link_of_input_is_refused(rec_csv, tmp_path, capsys):
    link = tmp_path / "other_name.csv"
    os.link(rec_csv, link)
    before = rec_csv.read_bytes()
    assert _run(["estimate", rec_csv, "--out", link]) == 2
    assert "hard link" in _err_line(capsys)
    assert rec_csv.read_bytes() == before
    # through another spelling of the path (.., symlinked folder) too
    assert _run(["estimate", rec_csv, "--out", tmp_path / "sub" / ".." / "rec.csv"]) == 2


@pytest.mark.parametrize("opt", ["--params", "--calib", "--format"])
def test_out_equal_to_option_file_is_refused(rec_csv, tmp_path, capsys, opt):
    side = tmp_path / "side.csv"  # a .csv so that the --out suffix check passes first
    side.write_text("[filter]\n")
    before = side.read_bytes()
    assert _run(["estimate", rec_csv, opt, side, "--out", side]) == 2
    assert f"the {opt} file" in _err_line(capsys)
    assert side.read_bytes() == before


def test_evaluate_json_over_input_is_refused(rec_csv, capsys):
    before = rec_csv.read_bytes()
    assert _run(["evaluate", rec_csv, "--json", rec_csv]) == 2
    assert "--json" in _err_line(capsys)
    assert rec_csv.read_bytes() == before


def test_evaluate_json_over_file_in_input_dir_is_refused(rec_csv, tmp_path, capsys):
    before = rec_csv.read_bytes()
    assert _run(["evaluate", tmp_path, "--json", rec_csv]) == 2
    _err_line(capsys)
    assert rec_csv.read_bytes() == before


def test_report_and_firmware_run_out_over_input_refused(rec_csv, tmp_path, capsys):
    before = rec_csv.read_bytes()
    assert _run(["report", rec_csv, "--out", rec_csv]) == 2
    _err_line(capsys)
    fw = tmp_path / "fw"
    fw.mkdir()
    assert _run(["firmware-run", fw, rec_csv, "--out", rec_csv]) == 2
    _err_line(capsys)
    assert rec_csv.read_bytes() == before


# ----------------------------------------------------------------------------- D2
_SWALLOW = r'''
import gc, os, signal, sys
import acs_jax.cli.estimate as e
from acs_jax.cli.main import main
orig = e.estimate_quat
def cb(phase, info):
    # Ctrl-C delivered while the garbage collector runs a callback (as JAX's _xla_gc_callback):
    # the KeyboardInterrupt raised there is printed as "Exception ignored in" and swallowed
    if phase == "start" and cb in gc.callbacks:
        gc.callbacks.remove(cb)
        os.kill(os.getpid(), signal.SIGINT)
        for _ in range(10000):
            pass
def est(*a, **k):
    gc.callbacks.append(cb)
    gc.collect()
    return orig(*a, **k)
e.estimate_quat = est
sys.exit(main(sys.argv[1:]))
'''


def test_ctrl_c_swallowed_by_gc_callback_still_stops(rec_csv, tmp_path):
    """The D2 mechanism, deterministic: the interrupt is swallowed, the run must not count."""
    out = tmp_path / "att.csv"
    out.write_text("old output\n")
    p = subprocess.run([sys.executable, "-c", _SWALLOW, "estimate", str(rec_csv), "--out", str(out)],
                       cwd=REPO, capture_output=True, text=True, timeout=300)
    assert p.returncode == 130, p.stderr
    assert "interrupted" in p.stderr  # the swallowed interrupt still stopped the run
    assert "Exception ignored" not in p.stderr and "Traceback" not in p.stderr
    assert out.read_text() == "old output\n"
    assert [f.name for f in tmp_path.iterdir() if f.name.startswith(".att")] == []


@pytest.mark.parametrize("delay", [1.0, 3.0])
def test_sigint_keeps_old_output(rec_csv, tmp_path, delay):
    """A real Ctrl-C (SIGINT) to ``acs-jax estimate --backend jax`` during JAX's import and
    compilation (where D2 was seen): exit 130, old output byte-identical."""
    out = tmp_path / "att.csv"
    old = b"t,qw,qx,qy,qz,roll_deg,pitch_deg,yaw_deg\n0,1,0,0,0,0,0,0\n"
    out.write_bytes(old)
    proc = subprocess.Popen([sys.executable, "-m", "acs_jax", "estimate", str(rec_csv), "--backend", "jax",
                             "--out", str(out)],
                            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(delay)
    if proc.poll() is not None:
        proc.communicate()
        pytest.skip(f"the run ended within {delay} s, before the interrupt")
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=300)
    assert "Traceback" not in err and "Exception ignored" not in err
    if proc.returncode == 0:
        # the command had finished (output written) and was shutting down: the late Ctrl-C
        # is ignored, the output is the whole new one (before the fix: killed by SIGINT, -2)
        lines = out.read_text().splitlines()
        assert lines[0].startswith("t,") and len(lines) == 2001, err
        pytest.skip(f"the command had finished within {delay} s; the late interrupt was ignored")
    assert proc.returncode == 130, err
    assert out.read_bytes() == old


def test_interrupt_flag_blocks_atomic_write(tmp_path):
    from acs_jax.atomic import atomic_write, clear_interrupt, note_interrupt

    out = tmp_path / "x.txt"
    out.write_text("old")
    note_interrupt()
    try:
        with pytest.raises(KeyboardInterrupt):
            with atomic_write(out) as f:
                f.write("new")
    finally:
        clear_interrupt()
    assert out.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.txt"]


# ----------------------------------------------------------------------------- D10-D13
def _fake_estimate(monkeypatch):
    """estimate without the filter (identity attitudes): the OS-error tests need only the writer."""
    import numpy as np

    import acs_jax.cli.estimate as e

    monkeypatch.setattr(e, "estimate_quat", lambda rec, *a, **k: np.tile([1.0, 0, 0, 0], (rec.n, 1)))


def test_read_only_output_folder(rec_csv, tmp_path, capsys, monkeypatch):
    _fake_estimate(monkeypatch)
    ro = tmp_path / "ro"
    ro.mkdir()
    if os.geteuid() == 0:  # root ignores 0555: the kernel's answer on a read-only mount, simulated
        real = __import__("tempfile").mkstemp

        def erofs(*a, **k):
            if str(k.get("dir", "")) == str(ro):
                raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(ro / (k["prefix"] + "abc" + k["suffix"])))
            return real(*a, **k)

        monkeypatch.setattr("tempfile.mkstemp", erofs)
        want = "EROFS"
    else:
        ro.chmod(0o555)
        want = "EACCES"
    try:
        assert _run(["estimate", rec_csv, "--out", ro / "att.csv"]) == 2
    finally:
        ro.chmod(0o755)
    line = _err_line(capsys)
    assert str(ro / "att.csv") in line and want in line


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="no /dev/full")
@pytest.mark.parametrize("suffix", [".csv", ".mcap"])
def test_full_disk(rec_csv, tmp_path, capsys, monkeypatch, suffix):
    """ENOSPC: the temporary file is /dev/full (writes fail with ENOSPC, as on a full disk)."""
    if suffix == ".mcap":
        pytest.importorskip("mcap")
        from acs_jax.io import save_recording, load_recording

        src = tmp_path / "rec.mcap"
        save_recording(load_recording(rec_csv), src)
    else:
        src = rec_csv
    _fake_estimate(monkeypatch)
    import acs_jax.atomic as atomic

    real = atomic.tempfile.mkstemp

    def to_dev_full(*a, **k):
        fd, name = real(*a, **k)
        os.close(fd)
        os.unlink(name)
        os.symlink("/dev/full", name)
        return os.open(name, os.O_WRONLY), name

    monkeypatch.setattr(atomic.tempfile, "mkstemp", to_dev_full)
    monkeypatch.setattr(atomic.os, "chmod", lambda *a, **k: None)  # don't chmod /dev/full
    out = tmp_path / ("att" + suffix)
    out.write_bytes(b"old")
    assert _run(["estimate", src, "--out", out]) == 2
    line = _err_line(capsys)
    assert str(out) in line and "ENOSPC" in line and "No space left" in line
    assert out.read_bytes() == b"old"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".att")]


def test_output_name_too_long(rec_csv, tmp_path, capsys, monkeypatch):
    _fake_estimate(monkeypatch)
    out = tmp_path / ("a" * 300 + ".csv")
    assert _run(["estimate", rec_csv, "--out", out]) == 2
    line = _err_line(capsys)
    assert "ENAMETOOLONG" in line and "a" * 300 in line


def test_folder_where_a_file_is_expected(rec_csv, tmp_path, capsys):
    d = tmp_path / "adir"
    d.mkdir()
    assert _run(["estimate", rec_csv, "--params", d, "--out", tmp_path / "o.csv"]) == 2
    assert str(d) in _err_line(capsys)
    assert _run(["estimate", d / "..", "--out", tmp_path / "o.csv", "--format", "csv"]) == 2
    _err_line(capsys)
    assert _run(["evaluate", rec_csv, "--json", d]) == 2
    assert "is a directory" in _err_line(capsys)
    assert _run(["estimate", rec_csv, "--calib", d, "--out", tmp_path / "o.csv"]) == 2
    assert str(d) in _err_line(capsys)
    assert _run(["estimate", rec_csv, "--format", d, "--out", tmp_path / "o.csv"]) == 2
    assert str(d) in _err_line(capsys)


def test_describe_os_error():
    from acs_jax.cli.main import describe_os_error

    assert describe_os_error(OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), "/x/y.csv")) == \
        "/x/y.csv: No space left on device [ENOSPC]"
    assert describe_os_error(IsADirectoryError(errno.EISDIR, "Is a directory", "d")) == "d: Is a directory [EISDIR]"


def test_every_command_refuses_out_over_input(rec_csv, tmp_path, capsys):
    """The check runs in cli/main.py for every command with --out/--json (calibrate, tune …)."""
    before = rec_csv.read_bytes()
    cfg = tmp_path / "tune.toml"
    cfg.write_text("[tune]\n")
    for argv in (["calibrate", "apply", rec_csv, "--calib", tmp_path / "c.toml", "--out", rec_csv],
                 ["tune", "--config", cfg, "--out", cfg],
                 ["tune", "--config", cfg, "--json", cfg]):
        assert _run(argv) == 2, argv
        assert "refusing to overwrite an input" in _err_line(capsys), argv
    assert rec_csv.read_bytes() == before and cfg.read_text() == "[tune]\n"


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads files whatever their mode")
def test_unreadable_input_names_the_errno(tmp_path, capsys):
    p = tmp_path / "locked.hdf5"
    p.write_bytes((FIXTURES / "broad_02_excerpt.hdf5").read_bytes())
    p.chmod(0)
    try:
        assert _run(["estimate", p, "--out", tmp_path / "o.csv"]) == 2
    finally:
        p.chmod(0o644)
    line = _err_line(capsys)
    assert "EACCES" in line and "corrupt" not in line


def test_error_after_an_interrupt_counts_as_the_interrupt(rec_csv, tmp_path, monkeypatch, capsys):
    """Ctrl-C also kills child processes (the C backend's compiler): the error that follows is the interrupt (130)."""
    import acs_jax.cli.estimate as e
    from acs_jax.atomic import note_interrupt
    from acs_jax.cli.main import CLIError

    def dying(*a, **k):
        note_interrupt()  # what the SIGINT handler does
        raise CLIError("gcc: terminated by signal 2")

    monkeypatch.setattr(e, "estimate_quat", dying)
    out = tmp_path / "att.csv"
    out.write_text("old")
    assert _run(["estimate", rec_csv, "--out", out]) == 130
    assert "interrupted" in capsys.readouterr().err
    assert out.read_text() == "old"


def test_interrupt_flag_does_not_outlive_the_command(rec_csv, tmp_path, monkeypatch):
    from acs_jax.atomic import atomic_write, interrupted

    import acs_jax.cli.estimate as e
    from acs_jax.atomic import note_interrupt

    def dying(*a, **k):
        note_interrupt()
        raise KeyboardInterrupt

    monkeypatch.setattr(e, "estimate_quat", dying)
    assert _run(["estimate", rec_csv, "--out", tmp_path / "o.csv"]) == 130
    assert not interrupted()
    with atomic_write(tmp_path / "later.txt") as f:  # a library write after the command still works
        f.write("x")
    assert (tmp_path / "later.txt").read_text() == "x"


def test_ros2_bag_directory_is_read_without_format(tmp_path):
    pytest.importorskip("mcap")
    from acs_jax.io import load_recording
    from acs_jax.io.mcap_io import save_ros2_bag

    rec = load_recording(FIX)
    bag = save_ros2_bag(rec, tmp_path / "bag")
    got = load_recording(bag)
    assert got.n == rec.n
    np = pytest.importorskip("numpy")
    np.testing.assert_allclose(got.gyr, rec.gyr, rtol=1e-6)
