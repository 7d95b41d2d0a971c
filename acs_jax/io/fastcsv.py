"""CSV rows of numbers, fast: a small C formatter (compiled once into the user cache where a C
compiler is found) with a pure-Python fallback giving the same text.

Each value is written as Python's ``"%.9g" % v`` writes it (9 significant digits: every
float32 reads back exactly), except columns marked as time stamps, written as ``%.15g``
where that reads back as the same float64 and ``%.17g`` otherwise. Python's ``%`` costs
about 1 µs per value on a busy 2-core CPU (8 s for a million 8-column rows); the C about
50 ns.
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

__all__ = ["format_rows", "format_rows_py", "c_formatter"]

_SRC = r"""
#include <math.h>
#include <stdio.h>

static const double P10[23] = {1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14,
                               1e15, 1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22};

static double p10(int k) { return k <= 22 ? P10[k] : pow(10.0, (double)k); }

/* P significant digits of mantissa m (10^(P-1) <= m < 10^P) and exponent e, laid out as C's and
   CPython's %g: trailing zeros dropped, fixed notation for -4 <= e < P, else d.ddde+XX. */
static int emit(char *o, int neg, long long m, int P, int e)
{
    char *s = o, d[20];
    int j, sig = P;
    if (neg) *s++ = '-';
    for (j = P - 1; j >= 0; --j) { d[j] = (char)('0' + (int)(m % 10)); m /= 10; }
    while (sig > 1 && d[sig - 1] == '0') --sig;
    if (e < -4 || e >= P) {
        int ae = e < 0 ? -e : e;
        *s++ = d[0];
        if (sig > 1) { *s++ = '.'; for (j = 1; j < sig; ++j) *s++ = d[j]; }
        *s++ = 'e';
        *s++ = e < 0 ? '-' : '+';
        if (ae >= 100) *s++ = (char)('0' + ae / 100);
        *s++ = (char)('0' + ae / 10 % 10);
        *s++ = (char)('0' + ae % 10);
    } else if (e >= 0) {
        for (j = 0; j <= e; ++j) *s++ = d[j];
        if (sig > e + 1) { *s++ = '.'; for (j = e + 1; j < sig; ++j) *s++ = d[j]; }
    } else {
        *s++ = '0';
        *s++ = '.';
        for (j = 0; j < -e - 1; ++j) *s++ = '0';
        for (j = 0; j < sig; ++j) *s++ = d[j];
    }
    return (int)(s - o);
}

/* "%.9g" of a double, as CPython formats it */
static int g9(double v, char *o)
{
    double a, m = 0.0;
    int e, it, k;
    if (!isfinite(v)) return sprintf(o, "%.9g", v);
    a = fabs(v);
    if (a == 0.0) return emit(o, signbit(v) != 0, 0, 1, 0);
    e = (int)floor(log10(a));
    for (it = 0; it < 4; ++it) {
        k = 8 - e;
        m = k >= 0 ? rint(a * p10(k)) : rint(a / p10(-k));
        if (m >= 1e9) ++e;
        else if (m < 1e8) --e;
        else break;
    }
    return emit(o, signbit(v) != 0, (long long)m, 9, e);
}

/* time stamps: "%.15g" if it reads back as v, else "%.17g" (CPython's text for both). The
   15-digit mantissa is exact whenever it reads back (v is then within 0.06 of its last digit);
   the 17-digit one is the exact product a*10^k as hi + lo (fma), rounded half to even. */
static int tstamp(double v, char *o)
{
    double a, m, hi, lo;
    int e, k, it;
    long long m17 = 0;
    if (!isfinite(v)) return sprintf(o, "%.17g", v);
    a = fabs(v);
    if (a == 0.0) return emit(o, signbit(v) != 0, 0, 1, 0);
    e = (int)floor(log10(a));
    for (it = 0; it < 4; ++it) {
        k = 14 - e;
        if (k < 0 || k > 22) return sprintf(o, "%.17g", v);
        m = rint(a * P10[k]);
        if (m >= 1e15) ++e;
        else if (m < 1e14) --e;
        else break;
    }
    if (m / P10[14 - e] == a) return emit(o, signbit(v) != 0, (long long)m, 15, e);
    e = (int)floor(log10(a));
    for (it = 0; it < 4; ++it) {
        k = 16 - e;
        if (k < 0 || k > 22) return sprintf(o, "%.17g", v);
        hi = a * P10[k];
        lo = fma(a, P10[k], -hi);
        m17 = (long long)hi + (long long)rint(lo);
        if (m17 >= 100000000000000000LL) ++e;
        else if (m17 < 10000000000000000LL) --e;
        else break;
    }
    return emit(o, signbit(v) != 0, m17, 17, e);
}

/* n rows of ncol doubles (row-major); kind[c]: 0 = %.9g, 1 = time stamp. Returns the bytes
   written (at most n * (ncol * 26 + 1)). */
unsigned long acs_csv_rows(unsigned long n, int ncol, const double *x, const int *kind, char *out);
unsigned long acs_csv_rows(unsigned long n, int ncol, const double *x, const int *kind, char *out)
{
    char *s = out;
    unsigned long i;
    int c;
    for (i = 0; i < n; ++i) {
        for (c = 0; c < ncol; ++c) {
            double v = x[i * (unsigned long)ncol + (unsigned long)c];
            if (c) *s++ = ',';
            s += kind[c] ? tstamp(v, s) : g9(v, s);
        }
        *s++ = '\n';
    }
    return (unsigned long)(s - out);
}
"""

_lib = None
_tried = False


def _cache() -> Path:
    root = os.environ.get("ACS_JAX_CACHE")
    return (Path(root) if root else Path.home() / ".cache" / "acs_jax") / "csv"


def c_formatter():
    """The compiled formatter (ctypes function), or None without a working C compiler."""
    global _lib, _tried
    if _tried:
        return _lib
    _tried = True
    cc = os.environ.get("CC", "gcc")
    if shutil.which(cc) is None:
        return None
    key = hashlib.sha256((cc + "\0" + _SRC).encode()).hexdigest()[:24]
    so = _cache() / key / "libacs_csv.so"
    try:
        if not so.exists():
            so.parent.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryDirectory(dir=so.parent) as tmp:
                c = Path(tmp) / "acs_csv.c"
                c.write_text(_SRC)
                out = Path(tmp) / so.name
                r = subprocess.run([cc, "-std=c99", "-O2", "-fPIC", "-shared", "-o", str(out), str(c), "-lm"],
                                   capture_output=True, text=True)
                if r.returncode != 0:
                    return None
                os.replace(out, so)
        lib = ctypes.CDLL(str(so))
        f = lib.acs_csv_rows
        f.restype = ctypes.c_ulong
        f.argtypes = [ctypes.c_ulong, ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
        _lib = f
    except OSError:
        return None
    return _lib


def format_rows_py(rows: np.ndarray, time_cols=(0,)) -> str:
    """The same text as :func:`format_rows`, by Python's ``%`` (one call per block)."""
    rows = np.asarray(rows, np.float64)
    k, nc = rows.shape
    if k == 0:
        return ""
    cols = []
    for c in range(nc):
        col = rows[:, c]
        if c in time_cols:
            s15 = ("%.15g," * k) % tuple(col.tolist())
            back = np.fromstring(s15, dtype=np.float64, sep=",")
            parts = s15.split(",")[:-1]
            for i in np.flatnonzero(back != col):
                parts[i] = "%.17g" % col[i]
            cols.append(parts)
        else:
            cols.append((("%.9g," * k) % tuple(col.tolist())).split(",")[:-1])
    return "".join(",".join(r) + "\n" for r in zip(*cols))


def format_rows(rows: np.ndarray, time_cols=(0,)) -> str:
    """CSV lines of a (k, ncol) float64 block: ``%.9g`` per value, ``time_cols`` as time stamps."""
    rows = np.ascontiguousarray(rows, np.float64)
    f = c_formatter()
    if f is None or rows.size == 0:
        return format_rows_py(rows, time_cols)
    k, nc = rows.shape
    kind = np.array([1 if c in time_cols else 0 for c in range(nc)], np.int32)
    buf = np.empty(k * (nc * 26 + 1) + 64, np.uint8)
    n = f(k, nc, rows.ctypes.data, kind.ctypes.data, buf.ctypes.data)
    return buf[:n].tobytes().decode("ascii")
