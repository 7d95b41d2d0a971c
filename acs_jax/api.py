"""The Python API for one recording, and the fast single-lane path under the command line.

:func:`estimate` filters NumPy arrays and returns NumPy attitudes, the way
``vqf.offlineVQF`` does::

    import acs_jax
    res = acs_jax.estimate(gyr, acc, mag, rate_hz=286.0)   # rad/s, m/s², µT; (N, 3) each
    res.quat      # (N, 4) w, x, y, z body→ENU
    res.rpy_deg   # (N, 3) roll, pitch, yaw (z-y'-x'') in degrees

Two backends compute the same filter (equal within float32 rounding, tests/test_api.py):

``c``
    the exported C filter (``firmware_export/``) through the host binding
    (:func:`acs_jax.export.host.host_filter`). The first run for a parameter set exports
    the header (JAX computes its constants) and compiles the library; the library's path
    is then kept in an index under :func:`cache_root` keyed by the parameter file's bytes
    (and calibration, settings, the C and header-generating sources), so a later run with
    the same files loads the library with ``ctypes`` and never imports JAX. For files and
    defaults the first build runs in a helper process too (:func:`start_c_build`), so the
    calling process never imports JAX and its memory stays that of the data.
``jax``
    :func:`acs_jax.filter.run` with the :class:`~acs_jax.filter.Quaternions` reducer, in
    fixed chunks of :data:`JAX_CHUNK` samples (the last padded with invalid samples), so
    one compiled kernel serves every length; the compiled kernel is kept in JAX's
    persistent compilation cache (``<cache_root>/jax``) for the next process.
``auto``
    ``c`` when a C compiler is on ``PATH`` (``$CC``, else ``gcc``), else ``jax``.

Memory is bounded: inputs go to the filter block by block as float32, and only the
quaternions come back (no per-sample diagnostics).
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import json
import os
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["estimate", "Estimate", "FilterSource", "SourceError", "filter_quaternions", "start_c_build", "cache_root",
           "enable_jax_cache", "have_compiler", "choose_backend", "BACKENDS", "JAX_CHUNK"]

BACKENDS = ("auto", "c", "jax")
JAX_CHUNK = 8192  # samples per compiled JAX chunk (one compile serves every length)
C_BLOCK = 1 << 16  # samples converted to float32 and handed to the C at a time
_INDEX_VERSION = b"acs_jax fast path v1"
_PKG = Path(__file__).resolve().parent


def cache_root() -> Path:
    """``$ACS_JAX_CACHE`` or ``~/.cache/acs_jax``: the C library index (``fast/``) and
    JAX's compilation cache (``jax/``)."""
    root = os.environ.get("ACS_JAX_CACHE")
    return Path(root) if root else Path.home() / ".cache" / "acs_jax"


_jax_cache_on = False


def enable_jax_cache() -> None:
    """Point JAX's persistent compilation cache at ``<cache_root>/jax`` (every compile kept)."""
    global _jax_cache_on
    if _jax_cache_on:
        return
    import jax

    d = cache_root() / "jax"
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError:
        return  # an unwritable home: run without the cache
    jax.config.update("jax_compilation_cache_dir", str(d))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    _jax_cache_on = True


def have_compiler() -> bool:
    """Whether the host C compiler the binding uses (``$CC``, default ``gcc``) is on PATH."""
    return shutil.which(os.environ.get("CC", "gcc")) is not None


def choose_backend(backend: str = "auto") -> str:
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if backend == "auto":
        return "c" if have_compiler() else "jax"
    return backend


class SourceError(ValueError):
    """A parameter or calibration file could not be read: ``option`` (``params`` /
    ``calib``), ``path`` and the one-line ``reason``."""

    def __init__(self, option: str, path, reason: str):
        super().__init__(f"{path}: {reason}" if str(path) not in reason else reason)
        self.option, self.path, self.reason = option, path, reason


def _firmware_src() -> Path:
    wheel = _PKG / "_firmware"
    return wheel if wheel.is_dir() else _PKG.parent / "firmware_export"


@functools.lru_cache(maxsize=1)
def _config_class():
    """:class:`acs_jax.filter.config.FilterConfig`, loaded from its file alone when the
    ``acs_jax.filter`` package (whose ``__init__`` imports JAX) is not imported yet."""
    mod = sys.modules.get("acs_jax.filter.config")
    if mod is None:
        import importlib.util

        name = "_acs_jax_filter_config_standalone"
        mod = sys.modules.get(name)
        if mod is None:
            spec = importlib.util.spec_from_file_location(name, _PKG / "filter" / "config.py")
            mod = importlib.util.module_from_spec(spec)
            sys.modules[name] = mod
            spec.loader.exec_module(mod)
    return mod.FilterConfig


@functools.lru_cache(maxsize=1)
def _code_fingerprint() -> bytes:
    """SHA-256 over the sources that decide the exported header and library: the C, the
    binding, and the Python that reads parameter files and computes the constants."""
    h = hashlib.sha256(_INDEX_VERSION)
    fw = _firmware_src()
    files = sorted(p for p in fw.glob("*.[ch]") if p.name != "acs_params.h")
    files += sorted((fw / "host").glob("*.c"))
    files += [_PKG / n for n in ("config.py", "params.py", "filter/params.py", "filter/config.py", "filter/files.py",
                                 "filter/ops.py",
                                 "calibration/model.py", "calibration/io.py")]
    files += sorted((_PKG / "export").glob("*.py"))
    for p in files:
        h.update(p.name.encode() + b"\0")
        try:
            h.update(p.read_bytes())
        except OSError:
            h.update(b"(missing)")
    h.update(os.environ.get("CC", "gcc").encode())
    return h.digest()


def _tree_bytes(obj) -> bytes:
    import jax

    return b"".join(np.ascontiguousarray(np.asarray(leaf)).tobytes() + str(np.asarray(leaf).dtype).encode()
                    for leaf in jax.tree.leaves(obj))


class FilterSource:
    """What the filter runs with: parameters (None = defaults, a TOML path, or a
    :class:`~acs_jax.filter.FilterParams`), an optional :class:`~acs_jax.filter.FilterConfig`
    (None: the file's ``[config]``, else the defaults) and a calibration (None, a TOML path
    with ``[calibration]``, or a :class:`~acs_jax.calibration.model.Calibration`).

    Files are read (and JAX imported) only when a backend needs the objects: a warm C run
    needs only the bytes of the files."""

    def __init__(self, params=None, config=None, calib=None):
        self.params_spec, self.config_spec, self.calib_spec = params, config, calib
        self._loaded = None
        self._calib = None
        self._six_axis = None

    def for_mode(self, use_mag: bool) -> "FilterSource":
        """This source as a run in that mode takes it. Without parameters (the defaults), a
        6-axis run (``use_mag`` False, or a given config with ``use_mag = false``) takes the
        6-axis defaults, ``configs/default_6d.toml`` (:func:`acs_jax.config.default_params_file`);
        every other source is returned as it is. Reads nothing and imports no JAX."""
        if self.params_spec is not None:
            return self
        if use_mag and (self.config_spec is None or getattr(self.config_spec, "use_mag", True)):
            return self
        if self._six_axis is None:
            from acs_jax.config import default_params_file

            self._six_axis = FilterSource(default_params_file(False), self.config_spec, self.calib_spec)
        return self._six_axis

    @staticmethod
    def _is_path(x) -> bool:
        return isinstance(x, (str, os.PathLike))

    def load(self):
        """``(FilterParams, FilterConfig, calibration or None)`` (imports JAX)."""
        if self._loaded is None:
            from acs_jax.filter.config import FilterConfig

            p, cfg = self.params_spec, self.config_spec
            if p is None:
                from acs_jax.filter.files import load_filter
                params, file_cfg = load_filter(None)
            elif self._is_path(p):
                from acs_jax.filter.files import load_filter
                try:
                    params, file_cfg = load_filter(p)
                except FileNotFoundError:
                    raise SourceError("params", p, "no such file") from None
                except (ValueError, KeyError, TypeError) as e:
                    raise SourceError("params", p, str(e.args[0] if e.args else e)) from None
            else:
                params, file_cfg = p, FilterConfig.shipped()
            cfg = file_cfg if cfg is None else cfg
            calib = self.calib_spec
            if self._is_path(calib):
                from acs_jax.calibration.io import load_calibration

                try:
                    calib = load_calibration(calib)
                except FileNotFoundError:
                    raise SourceError("calib", self.calib_spec, "no such file") from None
                except (ValueError, KeyError, TypeError) as e:
                    raise SourceError("calib", self.calib_spec, str(e.args[0] if e.args else e)) from None
            self._loaded = (params, cfg, calib)
        return self._loaded

    def light_config(self):
        """The :class:`FilterConfig` this source runs with, read without JAX (the given
        config, else the parameter file's ``[config]``, else the shipped default); None when
        the file cannot be read or parsed (the loader reports it)."""
        FC = _config_class()
        if self.config_spec is not None:
            return self.config_spec
        if not self._is_path(self.params_spec):
            return FC.shipped()
        import tomllib

        try:
            table = tomllib.loads(Path(self.params_spec).read_text(encoding="utf-8")).get("config")
            return FC.from_toml_table(table, source=str(self.params_spec)) if isinstance(table, dict) else FC.shipped()
        except (OSError, ValueError, TypeError):
            return None

    def schedule_samples(self, dt_med: float | None):
        """``(needs the rate, correct_every)`` when the schedule is set in Hz (the config's
        ``correction_hz`` without ``correct_every``, as the defaults have it): resolved by
        :meth:`FilterConfig.for_rate` for the median step ``dt_med``; ``(False, None)`` when
        the config gives ``correct_every``. Reads the file's ``[config]`` without JAX."""
        cfg = self.light_config()
        if cfg is None:
            return False, None  # the loader reports it
        if getattr(cfg, "correct_every", 1) is not None:
            return False, None
        return True, (None if dt_med is None else cfg.for_rate(1.0 / dt_med).correct_every)

    def c_key(self, use_mag: bool, dt_med: float | None = None) -> str | None:
        """Index key of the C library for these sources (None when it cannot be known
        yet: a schedule in Hz before the recording's rate is known)."""
        needs, n = self.schedule_samples(dt_med)
        if needs and n is None:
            return None
        h = hashlib.sha256(_code_fingerprint())
        h.update(b"schedule\0" + str(n).encode())
        for name, spec in (("params", self.params_spec), ("calib", self.calib_spec)):
            h.update(name.encode() + b"\0")
            if spec is None:
                h.update(b"(none)")
            elif self._is_path(spec):
                try:
                    h.update(Path(spec).read_bytes())
                except OSError:
                    return None  # let the loader report it
            else:
                h.update(_tree_bytes(spec))
        cfg = self.config_spec
        h.update(b"config\0" + (b"(file)" if cfg is None else repr(sorted(vars(cfg).items())).encode()))
        h.update(b"use_mag\0" + (b"1" if use_mag else b"0"))
        return h.hexdigest()[:32]


# ----------------------------------------------------------------------------- C backend
_F = ctypes.POINTER(ctypes.c_float)


class _CLib:
    """The compiled filter loaded from its cached path: ``acs_init(state, NULL)`` takes the
    settings the library was exported with (``ACS_DEFAULT_*``), so no struct layout is
    needed here and nothing of JAX is imported."""

    def __init__(self, lib_path):
        L = ctypes.CDLL(str(lib_path))
        L.acs_state_sizeof.restype = ctypes.c_ulong
        L.acs_init.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
        L.acs_run.argtypes = [ctypes.c_void_p, ctypes.c_ulong, _F, _F, _F, _F, _F, _F, _F]
        self.lib = L
        self._state = ctypes.create_string_buffer(int(L.acs_state_sizeof()))
        L.acs_init(self._state, None)

    def run(self, gyr, acc, mag, temp, dt):
        n = gyr.shape[0]
        q = np.empty((n, 4), np.float32)

        def ptr(a):
            return None if a is None else a.ctypes.data_as(_F)

        self.lib.acs_run(self._state, n, ptr(gyr), ptr(acc), ptr(mag), ptr(temp), ptr(dt), ptr(q), None)
        return q, None


def _index_path(key: str) -> Path:
    return cache_root() / "fast" / f"{key}.json"


def _index_entry(key: str | None):
    if key is None:
        return None
    try:
        entry = json.loads(_index_path(key).read_text())
        if Path(entry["lib"]).is_file():
            return entry
    except (OSError, ValueError, KeyError, TypeError):
        pass
    return None


_pending: dict = {}  # key -> Popen of a helper process exporting and compiling the C


def _files_only(src: FilterSource) -> bool:
    """Whether a helper process can rebuild ``src`` from its arguments (files or defaults)."""
    return src.config_spec is None and all(x is None or FilterSource._is_path(x)
                                           for x in (src.params_spec, src.calib_spec))


def _median_dt(dt) -> float | None:
    """The median positive time step (as :meth:`FilterConfig.for_dt` takes it)."""
    d = np.asarray(dt, np.float64)
    d = d[np.isfinite(d) & (d > 0)]
    return float(np.median(d)) if d.size else None


def start_c_build(src: FilterSource, use_mag: bool, dt_med: float | None = None) -> None:
    """Start exporting and compiling the C filter for ``src`` in a helper process (JAX is
    imported there, not here) unless the index has it; :func:`_c_filter` waits for it. The
    command line starts it before reading the recording, so both run at once."""
    src = src.for_mode(use_mag)
    if not have_compiler() or not _files_only(src):
        return
    key = src.c_key(use_mag, dt_med)
    if key is None or key in _pending or _index_entry(key) is not None:
        return
    import subprocess

    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(_PKG.parent), os.environ.get("PYTHONPATH", "")])}
    args = ["" if x is None else os.fspath(x) for x in (src.params_spec, src.calib_spec)]
    _pending[key] = subprocess.Popen(
        [sys.executable, "-c", "import sys; from acs_jax.api import _build_child; sys.exit(_build_child(sys.argv[1:]))",
         *args, "1" if use_mag else "0", key, "" if dt_med is None else repr(dt_med)], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL, env=env)


def _build_child(argv) -> int:
    """Helper process of :func:`start_c_build`: export, compile, write the index entry."""
    params, calib, use_mag, key = argv[0] or None, argv[1] or None, argv[2] == "1", argv[3]
    dt_med = float(argv[4]) if argv[4] else None
    try:  # indexed under the parent's key (the sources may change while it runs: developers)
        _c_filter_cold(FilterSource(params, None, calib), use_mag, key, dt_med)
    except Exception:  # noqa: BLE001 - the parent repeats the build in-process and reports the error
        return 1
    return 0


def _c_filter(src: FilterSource, use_mag: bool, dt_med: float | None = None):
    """``(runner with .run(g, a, m, temp, dt) -> (q, rpy), effective use_mag)``: the indexed
    library if there is one; else built in a helper process (files and defaults) or here."""
    key = src.c_key(use_mag, dt_med)
    entry = _index_entry(key)
    if entry is None and key is not None and _files_only(src) and have_compiler():
        if key not in _pending:
            start_c_build(src, use_mag, dt_med)
        proc = _pending.pop(key, None)
        if proc is not None:
            proc.wait()
            entry = _index_entry(key)
    if entry is not None:
        return _CLib(entry["lib"]), bool(entry["use_mag"])
    return _c_filter_cold(src, use_mag, None, dt_med)


def _resolve(cfg, dt_med):
    """The config with a schedule set in Hz resolved for the recording's median step."""
    if getattr(cfg, "correct_every", 1) is None:
        if dt_med is None:
            raise ValueError("the schedule is set in Hz (correction_hz) and the recording has no positive time step")
        cfg = cfg.for_dt(np.array([dt_med]))
    return cfg


def _index(key: str | None, f, cfg) -> None:
    """Index the library of the host filter ``f`` under ``key`` (atomically; no index on failure)."""
    if key is None:
        return
    lib = getattr(f.lib, "_name", None)
    if lib and Path(lib).is_file():
        p = _index_path(key)
        try:
            p.parent.mkdir(parents=True, exist_ok=True)
            tmp = p.with_suffix(f".{os.getpid()}.tmp")
            tmp.write_text(json.dumps({"lib": str(lib), "use_mag": cfg.use_mag, "correct_every": cfg.correct_every}))
            os.replace(tmp, p)
        except OSError:
            pass  # no index: the next run exports again


def _c_filter_light(src: FilterSource, use_mag: bool, key: str | None = None, dt_med: float | None = None):
    """The first C build without JAX, or None when it needs JAX: the defaults or a shipped
    parameter file whose constants are in the precomputed table (:mod:`acs_jax.export.frozen`),
    no calibration and no config object. The header is rendered from the table by the same
    function the JAX path uses, so it is the same text (tests/test_precomputed.py)."""
    if src.calib_spec is not None or src.config_spec is not None:
        return None
    if not (src.params_spec is None or FilterSource._is_path(src.params_spec)):
        return None
    from acs_jax.export.frozen import precomputed_constants

    consts = precomputed_constants(src.params_spec)
    cfg = src.light_config()
    if consts is None or cfg is None:
        return None
    from acs_jax.export.header import header_from_constants
    from acs_jax.export.host import host_filter_from_header

    key = src.c_key(use_mag, dt_med) if key is None else key
    cfg = _resolve(cfg, dt_med).replace(use_mag=bool(cfg.use_mag and use_mag))
    f = host_filter_from_header(header_from_constants(consts, config=cfg), cfg)
    _index(key, f, cfg)
    return f, cfg.use_mag


def _c_filter_cold(src: FilterSource, use_mag: bool, key: str | None = None, dt_med: float | None = None):
    """Build the library (:func:`acs_jax.export.host.host_filter`): from precomputed
    constants without JAX where :func:`_c_filter_light` can, else exporting the header with
    JAX; index it by :meth:`FilterSource.c_key`; returns ``(CFilter, effective use_mag)``."""
    light = _c_filter_light(src, use_mag, key, dt_med)
    if light is not None:
        return light
    import inspect

    from acs_jax.export.host import host_filter

    key = src.c_key(use_mag, dt_med) if key is None else key
    params, cfg, calib = src.load()
    cfg = _resolve(cfg, dt_med).replace(use_mag=bool(cfg.use_mag and use_mag))
    kw = {"config": cfg} if "config" in inspect.signature(host_filter).parameters else {"use_mag": cfg.use_mag}
    f = host_filter(params, calib, **kw)
    _index(key, f, cfg)
    return f, cfg.use_mag


def _blocks_f32(n: int, block: int):
    for s in range(0, n, block):
        yield s, min(n, s + block)


def _f32(a, s, e):
    return None if a is None else np.ascontiguousarray(a[s:e], dtype=np.float32)


def _run_c(src, gyr, acc, mag, temp, dt, use_mag):
    runner, used = _c_filter(src, use_mag, _median_dt(dt))
    n = gyr.shape[0]
    q = np.empty((n, 4), np.float32)
    for s, e in _blocks_f32(n, C_BLOCK):
        qb, _ = runner.run(_f32(gyr, s, e), _f32(acc, s, e), _f32(mag, s, e) if used else None, _f32(temp, s, e),
                           _f32(dt, s, e))
        q[s:e] = qb
    return q, used


# ----------------------------------------------------------------------------- JAX backend
def _run_jax(src, gyr, acc, mag, temp, dt, use_mag, chunk: int = JAX_CHUNK):
    enable_jax_cache()
    from acs_jax.filter import Inputs, Quaternions, run

    params, cfg, calib = src.load()
    cfg = _resolve(cfg, _median_dt(dt)).replace(use_mag=bool(cfg.use_mag and use_mag))
    dtype = np.float32 if cfg.dtype == "float32" else np.float64
    n = gyr.shape[0]
    q = np.empty((n, 4), np.float32 if dtype == np.float32 else np.float64)
    state = None
    for s in range(0, n, chunk):
        e = min(n, s + chunk)
        k = e - s

        def col(a, width, fill):
            out = np.full((chunk, width) if width else (chunk,), fill, dtype)
            if a is not None:
                out[:k] = a[s:e]
            return out

        d = col(dt, 0, dt[e - 1])
        valid = np.zeros(chunk, bool)
        valid[:k] = True
        x = Inputs(gyr=col(gyr, 3, 0.0), acc=col(acc, 3, 0.0), mag=col(mag if cfg.use_mag else None, 3, 0.0),
                   temp=col(temp, 0, 25.0), dt=d, valid=valid)
        state, qc = run(params, cfg, x, calib, reducer=Quaternions(), chunk=chunk, state=state, return_state=True)
        q[s:e] = np.asarray(qc)[:k]
    return q, cfg.use_mag


MIN_CORRECTION_HZ = 10.0  # below this correction rate a warning says so (BROAD decimated to 48 Hz: N = 12 doubled the error)


def schedule_warning(src: FilterSource, dt) -> str | None:
    """A warning line when the schedule gives fewer than :data:`MIN_CORRECTION_HZ` corrections
    per second at the recording's rate (a ``correct_every`` in samples chosen for another rate)."""
    dt_med = _median_dt(dt)
    if dt_med is None:
        return None
    cfg = src.light_config()
    if cfg is None:
        return None  # the loader reports it
    rate = 1.0 / dt_med
    n = cfg.for_rate(rate).correct_every
    if rate / n < MIN_CORRECTION_HZ:
        return (f"warning: the schedule corrects at {rate / n:.3g} Hz (correct_every = {n} at {rate:.4g} Hz); "
                f"below {MIN_CORRECTION_HZ:g} Hz the filter loses accuracy: set [config] correction_hz (e.g. 24) "
                "for a schedule in time, or a smaller correct_every")
    return None


def filter_quaternions(src: FilterSource, gyr, acc, mag=None, temp=None, dt=None, *, use_mag: bool = True,
                       backend: str = "auto", notes=None) -> tuple[np.ndarray, bool, str]:
    """Body→ENU quaternions (N, 4) of the filter over arrays in SI units (``dt`` (N,) the
    step before each sample, the first repeating the second); returns ``(q, used_mag, backend)``.
    ``use_mag`` False (or ``mag`` None) runs 6-axis; a ``[config] use_mag = false`` does too."""
    b = choose_backend(backend)
    use_mag = bool(use_mag and mag is not None)
    src = src.for_mode(use_mag)  # no --params: the defaults of the mode (6-axis: configs/default_6d.toml)
    if notes is not None:
        w = schedule_warning(src, dt)
        if w:
            notes(w)
    if b == "c":
        try:
            q, used = _run_c(src, gyr, acc, mag, temp, dt, use_mag)
            return q, used, "c"
        except Exception as e:  # noqa: BLE001 - a broken compiler under "auto": fall back to JAX
            from acs_jax.export.host import FirmwareBuildError

            if backend != "auto" or not isinstance(e, (FirmwareBuildError, OSError)):
                raise
            if notes is not None:
                notes(f"warning: C backend unavailable ({str(e).splitlines()[0]}); using JAX")
    q, used = _run_jax(src, gyr, acc, mag, temp, dt, use_mag)
    return q, used, "jax"


# ----------------------------------------------------------------------------- public API
@dataclass(frozen=True)
class Estimate:
    """Result of :func:`estimate`: ``quat`` (N, 4) w, x, y, z body→earth in ``frame``;
    ``rpy`` (N, 3) roll, pitch, yaw (z-y'-x'') in rad, ``rpy_deg`` in degrees; ``t`` (N,)
    the time stamps used; ``used_mag`` whether the magnetometer was used (9-axis);
    ``backend`` the one that ran. Also readable as a dict (``res["quat"]``)."""

    quat: np.ndarray
    rpy: np.ndarray
    t: np.ndarray
    frame: str
    used_mag: bool
    backend: str

    @property
    def rpy_deg(self) -> np.ndarray:
        return np.rad2deg(self.rpy)

    def __getitem__(self, key: str):
        if key not in ("quat", "rpy", "rpy_deg", "t", "frame", "used_mag", "backend"):
            raise KeyError(key)
        return getattr(self, key)

    def keys(self):
        return ("quat", "rpy", "rpy_deg", "t", "frame", "used_mag", "backend")




def attitude_in_frame(q_enu: np.ndarray, frame: str = "enu") -> tuple[np.ndarray, np.ndarray]:
    """``(q, rpy)`` in ``frame`` (``enu``/``ned``) of body→ENU quaternions: float64 maths,
    results in the dtype of ``q_enu``."""
    if frame not in ("enu", "ned"):
        raise ValueError(f"frame must be 'enu' or 'ned', got {frame!r}")
    from acs_jax.io.quat_np import enu_to_ned, to_rpy

    q = np.asarray(q_enu, np.float64)
    if frame == "ned":
        q = enu_to_ned(q)
    dt = np.asarray(q_enu).dtype
    return q.astype(dt), to_rpy(q).astype(dt)


def _as_array(name: str, a, n: int | None, width: int | None):
    try:
        arr = np.asarray(a, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: not an array of numbers") from None
    want = (n if n is not None else arr.shape[0] if arr.ndim else 0,) + ((width,) if width else ())
    if arr.shape != want:
        raise ValueError(f"{name}: shape {arr.shape}, expected {want} ({'N, ' + str(width) if width else 'N'})")
    return arr


def estimate(gyr, acc, mag=None, *, rate_hz: float | None = None, t=None, params=None, frame: str = "enu",
             config=None, calib=None, backend: str = "auto", temp=None, time_base: str = "auto",
             seq=None) -> Estimate:
    """Attitude of one recording from NumPy arrays, in SI units.

    ``gyr`` (N, 3) rad/s, ``acc`` (N, 3) m/s², ``mag`` (N, 3) µT or None (6-axis: roll and
    pitch absolute, yaw from the gyro only), ``temp`` (N,) °C or None. Give the timing as
    ``rate_hz`` (uniform) or ``t`` (N,) seconds, strictly increasing. ``params``: None
    (defaults), a TOML file with ``[filter]`` (and ``[config]``) or a
    :class:`~acs_jax.filter.FilterParams`; ``config`` a :class:`~acs_jax.filter.FilterConfig`
    overriding the file's; ``calib`` a TOML file with ``[calibration]`` or a
    :class:`~acs_jax.calibration.model.Calibration`. ``frame``: ``"enu"`` or ``"ned"``.
    ``backend``: ``"auto"``, ``"c"`` or ``"jax"`` (module docstring). ``time_base`` (with
    ``t``): ``"auto"`` re-times stamps that arrive in bursts (receive times of a buffered
    link) on a steady sample clock for the filter, ``"steady"`` always, ``"stamps"`` never
    (:mod:`acs_jax.io.retime`; a note goes to stderr); ``Estimate.t`` stays ``t``. ``seq``
    (N,): the sensor's own sample counter, if it has one (integers, wrapping at the least power
    of 2 or 10 above the largest): the re-timing then takes the clock from it
    (:func:`acs_jax.io.retime.counter_clock`, exact with lost samples).

    NaN/Inf, empty input or time stamps that do not increase raise
    :class:`acs_jax.recording.RecordingError` (a ``ValueError``) naming the array and row,
    as the file loaders do.
    """
    from acs_jax.io.validate import validate
    from acs_jax.recording import Recording, RecordingError

    if frame not in ("enu", "ned"):
        raise ValueError(f"frame must be 'enu' or 'ned', got {frame!r}")
    g = _as_array("gyr", gyr, None, 3)
    n = g.shape[0]
    a = _as_array("acc", acc, n, 3)
    m = None if mag is None else _as_array("mag", mag, n, 3)
    tp = None if temp is None else _as_array("temp", temp, n, None)
    if (rate_hz is None) == (t is None):
        raise ValueError("give the timing as exactly one of rate_hz= (Hz) or t= (s, shape (N,))")
    if t is None:
        if not (np.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz must be a positive number, got {rate_hz!r}")
        tt = np.arange(n, dtype=np.float64) / float(rate_hz)
    else:
        tt = _as_array("t", t, n, None)
    extras = {}
    if seq is not None:
        if t is None:
            raise ValueError("seq= (a sample counter) re-times stamps: give t= with it, not rate_hz=")
        from acs_jax.io.retime import CounterError, unwrap_counter

        sq = _as_array("seq", seq, n, None)
        try:
            unwrap_counter(sq)
        except CounterError as e:
            raise RecordingError(f"acs_jax.estimate: seq{'' if e.row is None else f' row {e.row}'}: {e.reason}") from None
        extras["seq"] = sq
    rec = Recording(t=tt, gyr=g, acc=a, mag=m, temp=tp, name="input", extras=extras)
    # the loaders' checks: empty, non-finite (array, column, row), time stamps; the units are the caller's
    rec = validate(rec, source="acs_jax.estimate", check_units=False, rows=np.arange(n), row_label="row")
    if t is not None:
        from acs_jax.io.retime import apply_time_base

        rec = apply_time_base(rec, time_base)
        for w in rec.extras.get("warnings", ()):
            print(f"warning: {w}", file=sys.stderr)
    src = FilterSource(params, config, calib)
    q, used, b = filter_quaternions(src, g, a, m, tp, rec.dt, use_mag=m is not None, backend=backend,
                                    notes=lambda s: print(s, file=sys.stderr))
    qf, rpy = attitude_in_frame(q, frame)
    return Estimate(quat=qf, rpy=rpy, t=tt, frame=frame, used_mag=used, backend=b)


def error_angles_np(q_est, q_ref) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """BROAD error angles (rad, float64) of ``q_err = q_est ⊗ q_ref⁻¹``: total
    ``2 atan2(‖v‖, |w|)``, heading ``2 atan2(|z|, |w|)``, inclination
    ``2 atan2(√(x²+y²), √(w²+z²))`` (NumPy twin of :func:`acs_jax.metrics.error_angles`)."""
    a = np.asarray(q_est, np.float64)
    b = np.asarray(q_ref, np.float64)
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    bx, by, bz = -bx, -by, -bz
    w = aw * bw - ax * bx - ay * by - az * bz
    x = aw * bx + ax * bw + ay * bz - az * by
    y = aw * by - ax * bz + ay * bw + az * bx
    z = aw * bz + ax * by - ay * bx + az * bw
    w = np.abs(w)
    total = 2.0 * np.arctan2(np.sqrt(x * x + y * y + z * z), w)
    heading = 2.0 * np.arctan2(np.abs(z), w)
    incl = 2.0 * np.arctan2(np.hypot(x, y), np.hypot(w, z))
    return total, heading, incl


def broad_rmse_np(q_est, q_ref, mask=None) -> dict[str, float]:
    """BROAD metric of one recording, ``{"total", "heading", "inclination"}`` RMSE in degrees
    over ``mask`` and the samples with a finite reference (NumPy, float64; equals
    :func:`acs_jax.metrics.broad_rmse` within its float32 rounding)."""
    ang = error_angles_np(q_est, q_ref)
    ok = np.all(np.isfinite(np.asarray(q_ref, np.float64)), axis=-1)
    if mask is not None:
        ok &= np.asarray(mask, bool)
    cnt = max(int(ok.sum()), 1)
    return {k: float(np.rad2deg(np.sqrt(np.sum(np.where(ok, v, 0.0) ** 2) / cnt)))
            for k, v in zip(("total", "heading", "inclination"), ang)}
