"""Host build of the exported C filter and its ctypes binding.

:func:`build_host` compiles a firmware directory (``acs_params.h`` + sources) into a
shared library with the strict flags the firmware must pass::

    gcc -std=c99 -Wall -Wextra -pedantic -Wdouble-promotion -Werror -ffp-contract=off -O2 -flto

(``-flto`` lets the filter's parts, one file per concept, inline into ``acs_update``; it
changes no rounding)

cached by the SHA-256 of the sources and flags under ``$ACS_JAX_CACHE`` (default
``~/.cache/acs_jax/firmware``). :class:`CFilter` calls the C directly: sample by sample
(:meth:`CFilter.update`) or over whole arrays (:meth:`CFilter.run`, one C loop).
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from acs_jax.export.sources import C_SOURCES, C_UNITS, FIRMWARE_SRC, write_firmware_dir

__all__ = ["STRICT_FLAGS", "cache_dir", "build_host", "CFilter", "host_filter", "host_filter_from_header",
           "FirmwareBuildError", "StateStruct",
           "SettingsStruct", "state_fields"]

STRICT_FLAGS = ("-std=c99", "-Wall", "-Wextra", "-pedantic", "-Wdouble-promotion", "-Werror", "-ffp-contract=off")
BINDING_SRC = FIRMWARE_SRC / "host" / "acs_binding.c"


class FirmwareBuildError(RuntimeError):
    """The C did not compile (the message holds the compiler's output)."""


def cache_dir() -> Path:
    root = os.environ.get("ACS_JAX_CACHE")
    return Path(root) if root else Path.home() / ".cache" / "acs_jax" / "firmware"


def _cc() -> str:
    cc = os.environ.get("CC", "gcc")
    if shutil.which(cc) is None:
        raise FirmwareBuildError(f"C compiler {cc!r} not found (install gcc or set CC)")
    return cc


def build_host(src_dir: str | Path, opt: str = "-O2", extra_flags: tuple[str, ...] = ()) -> Path:
    """Compile ``src_dir``'s firmware into a cached shared library; returns its path."""
    src = Path(src_dir)
    missing = [n for n in (*C_SOURCES, "acs_params.h") if not (src / n).exists()]
    if missing:
        raise FileNotFoundError(f"{src}: not an exported firmware directory (missing {', '.join(missing)})")
    cc = _cc()
    flags = [*STRICT_FLAGS, opt, "-flto", *extra_flags, "-fPIC", "-shared"]
    h = hashlib.sha256(" ".join([cc, *flags]).encode())
    for n in sorted((*C_SOURCES, "acs_params.h")):
        h.update(n.encode() + b"\0" + (src / n).read_bytes())
    h.update(BINDING_SRC.read_bytes())
    out = cache_dir() / h.hexdigest()[:24] / "libacs_filter.so"
    if out.exists():
        return out
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=out.parent) as tmp:
        lib = Path(tmp) / out.name
        cmd = [cc, *flags, "-I", str(src), "-o", str(lib), *(str(src / c) for c in C_UNITS), str(BINDING_SRC), "-lm"]
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode != 0:
            raise FirmwareBuildError(f"{src}: host build failed: {' '.join(cmd)}\n{r.stderr.strip()}")
        os.replace(lib, out)
    return out


_F = ctypes.POINTER(ctypes.c_float)


def _arr(a, shape_tail=()) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(a, dtype=np.float32))


def _ptr(a: np.ndarray | None):
    return None if a is None else a.ctypes.data_as(_F)


class CFilter:
    """One instance of the C filter (its state lives in a ctypes buffer).

    ``use_mag`` / ``correct_every`` / ``sample_rate_hz`` / ``correction_hz`` / the sensor
    ranges: the C's ``acs_settings`` (None: the defaults exported in the library's
    ``acs_params.h``, ``acs_settings_default``). ``correction_hz`` without
    ``correct_every`` sets the schedule in time: the C derives N from ``sample_rate_hz``
    at init (:attr:`correct_every` is the N it took). :attr:`clipped` is the last sample's
    clipped code, ``run(..., return_clipped=True)`` every sample's."""

    def __init__(self, lib_path: str | Path, use_mag: bool | None = None, q0=None, correct_every: int | None = None,
                 *, sample_rate_hz: float | None = None, correction_hz: float | None = None,
                 gyr_range: float | None = None, acc_range: float | None = None, mag_range: float | None = None):
        self.lib = ctypes.CDLL(str(lib_path))
        L = self.lib
        L.acs_state_sizeof.restype = ctypes.c_ulong
        L.acs_settings_default.argtypes = [ctypes.c_void_p]
        L.acs_init.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
        L.acs_init_q.argtypes = [ctypes.c_void_p, _F, ctypes.c_void_p]
        L.acs_update.argtypes = [ctypes.c_void_p, _F, _F, _F, ctypes.c_float, ctypes.c_float]
        L.acs_get_quat.argtypes = [ctypes.c_void_p, _F]
        L.acs_get_rpy.argtypes = [ctypes.c_void_p, _F]
        L.acs_run.argtypes = [ctypes.c_void_p, ctypes.c_ulong, _F, _F, _F, _F, _F, _F, _F]
        L.acs_get_clipped.restype = ctypes.c_int
        L.acs_get_clipped.argtypes = [ctypes.c_void_p]
        L.acs_run_clipped.argtypes = [ctypes.c_void_p, ctypes.c_ulong, _F, _F, _F, _F, _F, _F, _F,
                                      ctypes.POINTER(ctypes.c_ubyte)]
        for name, n in (("acs_expf", 1), ("acs_atan2f", 2)):
            getattr(L, name).restype = ctypes.c_float
            getattr(L, name).argtypes = [ctypes.c_float] * n
        self.state_size = int(L.acs_state_sizeof())
        if self.state_size != ctypes.sizeof(StateStruct):
            raise FirmwareBuildError(f"{lib_path}: acs_state is {self.state_size} bytes, the ctypes mirror "
                                     f"(acs_jax.export.host.StateStruct) {ctypes.sizeof(StateStruct)}: they have drifted apart")
        self._state = ctypes.create_string_buffer(self.state_size)
        self.settings = SettingsStruct()
        L.acs_settings_default(ctypes.byref(self.settings))
        if use_mag is not None:
            self.settings.use_mag = int(bool(use_mag))
        if correct_every is not None:
            n = int(correct_every)
            if n != correct_every or n < 1:
                raise ValueError(f"correct_every must be a whole number >= 1, got {correct_every!r}")
            self.settings.correct_every = n
        elif correction_hz is not None:
            self.settings.correct_every = 0  # the schedule in time: derived at init
        for name, v in (("sample_rate_hz", sample_rate_hz), ("correction_hz", correction_hz),
                        ("gyr_range", gyr_range), ("acc_range", acc_range), ("mag_range", mag_range)):
            if v is not None:
                if not (float(v) >= 0.0 and np.isfinite(float(v))):
                    raise ValueError(f"{name} must be a finite number >= 0 (0: none), got {v!r}")
                setattr(self.settings, name, float(v))
        self.use_mag = bool(self.settings.use_mag)
        self.reset(q0)
        self.correct_every = int(StateStruct.from_buffer_copy(self._state.raw).correct_every)

    def reset(self, q0=None) -> None:
        if q0 is None:
            self.lib.acs_init(self._state, ctypes.byref(self.settings))
        else:
            q = _arr(q0)
            self.lib.acs_init_q(self._state, _ptr(q), ctypes.byref(self.settings))

    def update(self, gyr, acc, mag=None, temp: float = 25.0, dt: float = 0.01) -> np.ndarray:
        """One sample (SI units); returns the quaternion (w, x, y, z) body→ENU."""
        g, a = _arr(gyr), _arr(acc)
        m = _arr(np.zeros(3) if mag is None else mag)
        self.lib.acs_update(self._state, _ptr(g), _ptr(a), _ptr(m), float(temp), float(dt))
        return self.quat

    @property
    def quat(self) -> np.ndarray:
        q = np.empty(4, np.float32)
        self.lib.acs_get_quat(self._state, _ptr(q))
        return q

    @property
    def rpy(self) -> np.ndarray:
        """Roll, pitch, yaw in rad (ENU)."""
        r = np.empty(3, np.float32)
        self.lib.acs_get_rpy(self._state, _ptr(r))
        return r

    def long_run(self, n: int, gyr, acc, mag, dt, tol: float = 1e-5) -> tuple[int, float, float]:
        """``n`` updates cycling over the given samples, all in C; returns (bad outputs,
        min ‖q‖, max ‖q‖), bad = non-finite or ‖q‖ off 1 by more than ``tol``."""
        g, a, m, d = _arr(gyr), _arr(acc), _arr(mag), _arr(dt)
        L = self.lib
        L.acs_long_run.restype = ctypes.c_ulong
        L.acs_long_run.argtypes = [ctypes.c_void_p, ctypes.c_ulong, ctypes.c_ulong, _F, _F, _F, _F, ctypes.c_float,
                                   ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_double)]
        lo, hi = ctypes.c_double(), ctypes.c_double()
        bad = L.acs_long_run(self._state, int(n), int(d.shape[0]), _ptr(g), _ptr(a), _ptr(m), _ptr(d), float(tol),
                             ctypes.byref(lo), ctypes.byref(hi))
        return int(bad), lo.value, hi.value

    def state_bytes(self) -> bytes:
        return bytes(self._state.raw)

    @property
    def clipped(self) -> int:
        """The last sample's clipped readings: 1 gyro + 2 accelerometer + 4 magnetometer."""
        return int(self.lib.acs_get_clipped(self._state))

    def run(self, gyr, acc, mag=None, temp=None, dt=None, return_clipped: bool = False):
        """Filter whole arrays (N×3, N×3, N×3 or None, N or None, N); returns (q N×4, rpy N×3),
        and with ``return_clipped`` also every sample's clipped code (N, uint8)."""
        g, a = _arr(gyr), _arr(acc)
        n = g.shape[0]
        if g.shape != (n, 3) or a.shape != (n, 3) or dt is None or np.shape(dt) != (n,):
            raise ValueError(f"CFilter.run: expected gyr/acc (N, 3) and dt (N,), got {g.shape}, {a.shape}, {np.shape(dt)}")
        m = None if mag is None else _arr(mag)
        t = None if temp is None else _arr(temp)
        d = _arr(dt)
        q = np.empty((n, 4), np.float32)
        r = np.empty((n, 3), np.float32)
        if return_clipped:
            c = np.empty(n, np.uint8)
            self.lib.acs_run_clipped(self._state, n, _ptr(g), _ptr(a), _ptr(m), _ptr(t), _ptr(d), _ptr(q), _ptr(r),
                                     c.ctypes.data_as(ctypes.POINTER(ctypes.c_ubyte)))
            return q, r, c
        self.lib.acs_run(self._state, n, _ptr(g), _ptr(a), _ptr(m), _ptr(t), _ptr(d), _ptr(q), _ptr(r))
        return q, r

    # elementary functions, for accuracy tests
    def expf(self, x: float) -> float:
        return float(self.lib.acs_expf(x))

    def atan2f(self, y: float, x: float) -> float:
        return float(self.lib.acs_atan2f(y, x))


def host_filter(params, calib=None, use_mag: bool | None = None, q0=None, workdir: str | Path | None = None,
                config=None, rate_hz: float | None = None) -> CFilter:
    """Export ``params`` (+ ``calib``) into a cache directory, build it, return a :class:`CFilter`.

    ``config`` (a :class:`~acs_jax.filter.config.FilterConfig`): its schedule, sensor ranges
    (and, unless ``use_mag`` is given, its ``use_mag``) are the filter's settings; None:
    :func:`acs_jax.export.firmware.resolve_config` (a ``correct_every`` in ``params``, else
    the defaults). ``use_mag`` None: the config's (True by default). A schedule set in Hz
    (``correct_every`` None) needs the recording's ``rate_hz``: the C derives N from it
    at init, as :meth:`FilterConfig.for_rate` does."""
    from acs_jax.export.firmware import render_params_header, resolve_config

    cfg = resolve_config(params, config)
    if cfg.correct_every is None and rate_hz is None:
        raise ValueError("host_filter: the schedule is set in Hz (correction_hz); pass the recording's rate_hz")
    return host_filter_from_header(render_params_header(params, calib, config=cfg), cfg, use_mag, q0, workdir, rate_hz)


def host_filter_from_header(text: str, cfg, use_mag: bool | None = None, q0=None, workdir: str | Path | None = None,
                            rate_hz: float | None = None) -> CFilter:
    """:func:`host_filter` from the text of ``acs_params.h`` (no JAX: the text may come
    from :func:`acs_jax.export.header.header_from_constants` and the precomputed constants,
    :mod:`acs_jax.export.frozen`) and the config ``cfg`` it was rendered with. The sources
    go into a cache directory named by the text's SHA-256; the library is built once per
    sources and flags (:func:`build_host`)."""
    if cfg.correct_every is None and rate_hz is None:
        raise ValueError("host_filter: the schedule is set in Hz (correction_hz); pass the recording's rate_hz")
    key = hashlib.sha256(text.encode()).hexdigest()[:24]
    d = Path(workdir) if workdir else cache_dir() / "src" / key
    if not (d / "acs_params.h").exists() or (d / "acs_params.h").read_text() != text or any(
        not (d / n).exists() or (d / n).read_bytes() != (FIRMWARE_SRC / n).read_bytes() for n in C_SOURCES
    ):
        write_firmware_dir(d, text)
    return CFilter(build_host(d), use_mag=cfg.use_mag if use_mag is None else use_mag, q0=q0,
                   correct_every=cfg.correct_every, sample_rate_hz=rate_hz,
                   correction_hz=getattr(cfg, "correction_hz", None) if cfg.correct_every is None else None,
                   **{k: getattr(cfg, k, None) or 0.0 for k in ("gyr_range", "acc_range", "mag_range")})


class SettingsStruct(ctypes.Structure):
    """ctypes mirror of ``acs_settings`` (acs_settings.h)."""

    _fields_ = [("correct_every", ctypes.c_ulong), ("use_mag", ctypes.c_int), ("sample_rate_hz", ctypes.c_float),
                ("correction_hz", ctypes.c_float), ("gyr_range", ctypes.c_float), ("acc_range", ctypes.c_float),
                ("mag_range", ctypes.c_float)]


class StateStruct(ctypes.Structure):
    """ctypes mirror of ``acs_state`` (acs_state.h), every field in order; checked field by
    field (name, offset, size) against the C by tests/test_firmware_export.py, and its size
    at every :class:`CFilter` load."""

    _fields_ = [
        ("q", ctypes.c_float * 4), ("p_tilt", ctypes.c_float), ("p_yaw", ctypes.c_float),
        ("bias", ctypes.c_float * 3), ("p_bias", ctypes.c_float), ("lp_gyr", ctypes.c_float * 3),
        ("lp_acc", ctypes.c_float * 3), ("lp_mag", ctypes.c_float * 3), ("acc_earth", ctypes.c_float * 3),
        ("acc_earth_rate", ctypes.c_float * 3),
        ("mag_norm_ref", ctypes.c_float), ("mag_dip_ref", ctypes.c_float), ("mag_cand_norm", ctypes.c_float),
        ("mag_cand_dip", ctypes.c_float), ("mag_new_t", ctypes.c_float), ("t", ctypes.c_float),
        ("align_acc", ctypes.c_float * 3), ("align_mag", ctypes.c_float * 3), ("align_n", ctypes.c_float),
        ("align_gyr", ctypes.c_float * 3),
        ("phase", ctypes.c_ulong), ("n_since", ctypes.c_ulong), ("dt_since", ctypes.c_float),
        ("phi", ctypes.c_float * 3), ("acc_sum", ctypes.c_float * 3), ("acc_x", ctypes.c_float * 3),
        ("mag_sum", ctypes.c_float * 3), ("phi_sum", ctypes.c_float * 3),
        ("rest_acc", ctypes.c_float), ("acc_gate", ctypes.c_float), ("mag_gate", ctypes.c_float),
        ("correct_every", ctypes.c_ulong), ("gyr_clip_thr", ctypes.c_float), ("acc_clip_thr", ctypes.c_float),
        ("mag_clip_thr", ctypes.c_float), ("gyr_clip_k", ctypes.c_float),
        ("use_mag", ctypes.c_ubyte), ("clip_on", ctypes.c_ubyte), ("acc_clip", ctypes.c_ubyte),
        ("gyr_clip", ctypes.c_ubyte), ("mag_clip", ctypes.c_ubyte), ("clipped", ctypes.c_ubyte), ("aligned", ctypes.c_ubyte), ("started", ctypes.c_ubyte),
        ("cache_ok", ctypes.c_ubyte),
        ("c_key", ctypes.c_uint32), ("c_dt", ctypes.c_float), ("c_a_gyr", ctypes.c_float),
        ("c2_key", ctypes.c_uint32), ("c_a_acc", ctypes.c_float), ("c_a_mag", ctypes.c_float),
        ("cache2_ok", ctypes.c_ubyte),
    ]


def state_fields(f: CFilter) -> dict:
    """The filter state as a dict of NumPy float32 arrays (fields of ``acs_state``)."""
    s = StateStruct.from_buffer_copy(f.state_bytes())
    return {name: np.array(getattr(s, name), dtype=np.float32) for name, _ in StateStruct._fields_}  # counters exact below 2**24
