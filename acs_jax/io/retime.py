"""Sample times from bursty receive times: a steady sensor clock (``--time-base steady``).

A sensor that samples at a steady period ``T`` and hands its samples to a PC (a serial or
radio link that buffers them) is logged at the *receive* times

    t_i = τ_i + d_i,   d_i ≥ 0,   τ_{i+1} − τ_i = T   (k T where k − 1 samples were lost)

with ``τ_i`` the sample times and ``d_i`` the delivery delays. After a stall the buffered
samples arrive in a burst, a few ms apart: the filter integrates the gyro over each time
step, so a turn that arrives in a burst is under-counted (the Rasteiro fast runs: 42–63° of
a turn of at least 142°, ``benchmarks/RESULTS.md``). :func:`acs_jax.io.validate.time_base_bursts`
says when a log looks like this; :func:`steady_clock` estimates ``τ`` from ``t``:

1. **Period.**
   a. Over blocks of ``period_block_s`` of receive time the lower support line of the points
      ``(i, t_i)``, the line under every point that minimises ``Σ_i (t_i − a − b i)`` (the
      total delay: an LP whose optimum is the edge of the lower convex hull that spans the
      block's mean index), has slope ``b = T`` wherever some samples of the block's start and
      end arrived without delay. ``T₀`` is the median of the blocks' slopes. A block with a
      lost sample has a slope ``T (1 + k/n)``, so ``T₀`` is too long once most blocks hold one:
      2.7 % with 3 % of the samples lost, 7 % on the lossiest Rasteiro LSM9DS0 files.
   b. So the period is fitted to the lost-sample counts. Every edge of every block's lower
      hull joins two rows that arrived with less delay than those between them, ``Δi`` rows
      and ``Δt`` seconds apart: ``Δt ≈ (Δi + k) T`` with ``k ≥ 0`` samples lost in between.
      ``T̂`` minimises over ``T ∈ [0.7, 1.05] T₀`` (a log grid, steps of 2·10⁻⁵)

          Σ_edges min(C, min_{k ≥ 0} [(Δt/T − Δi − k)² / 2σ² + λ k])

      with ``σ = 0.1`` periods (the endpoints' own delays), ``λ = 3`` (the cost of a lost sample,
      a prior of e⁻³ ≈ 5 %: a shorter period that explains every edge by more lost samples, a
      packetised link's alias ``T n/(n + 1)``, costs more) and ``C = 4.5`` (an edge that no count
      explains within 3σ, a delayed endpoint, costs the same for every ``T``); then, with each
      edge's count ``k``, ``T̂ = Σ Δt / Σ (Δi + k)`` over the edges within 3σ. Edges of a backlog
      drained faster than ``T₀/2`` per row are left out. Measured on a synthetic 100 Hz stream
      (``tests/test_io_retime.py``): within 0.1 % of ``T`` up to 10 % of the samples lost (the
      median of 1a: 0.75, 3.0 and 10.4 % off at 1, 3 and 10 %); beyond ~15 % lost the prior
      wins and ``T̂`` is the alias.
2. **Times.** Sample ``i`` cannot have been taken later than any later sample's receive
   time less the periods between them, ``τ_i ≤ t_j − (j − i) T`` for ``j ≥ i`` (a lost sample
   in between only loosens the bound), so

       τ̂_i = min_{i ≤ j ≤ i + M} (t_j − (j − i) T̂),   M = window_s / T̂

   which is exact as soon as a sample within the window arrived without delay (``window_s``
   must exceed the longest stall; stalls of the Rasteiro logs reach 0.8 s mid-run). A period
   error ``ε`` costs up to ``ε · window_s``, so the window is not made longer than it needs:
   the backlog of up to 3.8 s of samples that every Rasteiro log starts with (delivered
   2.5 ms apart, the sensor at rest) is only partly spread and keeps steps of ``T̂/4`` for up to
   1.1 s (a 6 s window spreads more of it and moves no file's gyro-robot correlation by more
   than 0.005, measured with the period of step 1b). ``τ̂_i ≤ t_i``. Inside a stall, lost
   samples between a row and the next one that arrived without delay cannot be told from
   receive times (there is no sample counter): there ``τ̂`` can be late by those periods.
3. **Order.** Where rows arrive faster than ``1/T̂`` over a whole window (rows repeated by
   the logger, a rate change), ``τ̂`` can step back; it is made strictly increasing with a
   least step of ``T̂/4``: ``τ̂_i ← max_{j ≤ i} (τ̂_j + (i − j) T̂/4)``.

Evidence on real data (``tests/test_io_retime.py``, :mod:`acs_jax.io.rasteiro`): on the 58
Rasteiro files the estimated period is a property of the unit, not of the file: 9.997–10.065 ms
LSM9DS0, 11.50–11.59 ms RM3100 units, 56 of the 58 within 0.3 % of their unit's median,
although the receive times' mean step ranges over 6.4–11.2 ms (step 1a alone: 10.02–10.78 ms on
the LSM9DS0, whose lossiest files lose 7–8 % of their samples; the median file 0.4 %). The gyro matches the
robot's reference (an independent measurement) better than on the stamps: the correlation
of the rate norms (:func:`acs_jax.io.rasteiro.estimate_ref_lag`) is higher by more than 0.005
on 16 files, within 0.005 on 41 and lower on one (V_500 S3 LSM9DS0, 0.872 → 0.854); on the
``Sequencia3`` files, whose first turn arrives in a burst, it goes from 0.85–0.99 to
0.96–0.99 but for that one. The reference lag fitted on the steady clock is the link's own,
−0.062 … −0.104 s, and the three units of one run agree on it within 23 ms (33 ms and lags to
−0.049 s with step 1a alone). The stamps' delays reach 1.5 s: the link delivers a backlog of
the samples taken before the log began, 2.5 ms apart.

**A sample counter** (:func:`counter_clock`; a CSV ``seq`` column, ``extras["seq"]``): where the
sensor numbers its samples, nothing has to be inferred. With the counter unwrapped to an
increasing index ``c_i`` (:func:`unwrap_counter`; a step of ``k`` is ``k − 1`` samples lost),
``τ_i = a + T c_i`` with ``(a, T)`` the lower support line of ``(c_i, t_i)`` over the whole
recording; exact inside stalls too (synthetic, 10 % lost: every sample within 0.1 period, where
steps 1–2 are several periods off inside stalls).

A clean stream (steady stamps with jitter) is not bursty and is left alone by the command
line's ``--time-base auto``; :func:`steady_clock` itself would move it by at most the jitter.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

__all__ = ["SteadyClock", "steady_clock", "steady_period", "support_slope", "block_hulls", "retime", "apply_time_base", "check_time_base", "clock_extras", "retime_note",
           "lost_samples", "counter_clock", "unwrap_counter", "CounterError", "TIME_BASES", "WINDOW_S", "PERIOD_BLOCK_S"]

WINDOW_S = 2.0  # s, forward window of the sample-time bound (longer than the longest stall)
PERIOD_BLOCK_S = 1.0  # s, blocks of the period estimate (short: most blocks hold no lost sample)
MIN_STEP = 0.25  # least step of the result, in periods
# step 1b, the lost-sample count: an edge's endpoints arrive within LOSS_SIGMA periods of
# their sample times; a lost sample costs LOSS_COST (a prior of e^-3 ~ 5 % per sample);
# an edge that no count explains within 3 sigma costs LOSS_OUTLIER whatever the period
LOSS_SIGMA = 0.1
LOSS_COST = 3.0
LOSS_OUTLIER = 4.5
PERIOD_SEARCH = (0.7, 1.05)  # candidate periods, times the median slope (losses only lengthen it)
PERIOD_GRID = 2e-5  # relative step of the candidate periods
MAX_EDGES = 4000  # edges the search uses at most
SEARCH_ROWS = 500  # longest edge (rows) the grid search uses
TIME_BASES = ("auto", "stamps", "steady")


@dataclass(frozen=True)
class SteadyClock:
    """:func:`steady_clock`'s result: sample times ``t`` (s), the period ``period_s`` and the
    receive delays ``delay`` (s, ``t_in − t``; ≥ 0 but where step 3 moved a time), the
    forward window ``window_s`` it used (0 for a counter clock), the method and, from a
    sample counter, the samples lost."""

    t: np.ndarray
    period_s: float
    delay: np.ndarray
    window_s: float
    method: str = "steady"  # "steady" (from the stamps alone) or "counter" (from a sample counter)
    lost: int | None = None  # samples lost, where a sample counter says so


def _lower_hull(y: np.ndarray, x: np.ndarray | None = None) -> np.ndarray:
    """Indices of the lower convex hull of the points ``(x_i, y_i)`` (``x`` increasing; the
    row index when None; monotone chain)."""
    xs = range(len(y)) if x is None else x
    h: list[int] = []
    for k in range(len(y)):
        while len(h) >= 2:
            i, j = h[-2], h[-1]
            # drop j when it lies on or above the chord i→k
            if (y[j] - y[i]) * (xs[k] - xs[i]) >= (y[k] - y[i]) * (xs[j] - xs[i]):
                h.pop()
            else:
                break
        h.append(k)
    return np.asarray(h)


def support_slope(t: np.ndarray) -> float:
    """Slope (s per sample) of the lower support line of ``(i, t_i)`` at the mean index."""
    y = np.asarray(t, np.float64) - float(t[0])
    return _hull_slope(y, _lower_hull(y))


def _spanning_edge(hx: np.ndarray, mid: float) -> int:
    """Position ``e`` of the lower hull's edge ``(h[e − 1], h[e])`` that spans ``mid`` (``hx``:
    the hull vertices' abscissae): the support line with the least total gap to the points."""
    return int(np.clip(np.searchsorted(hx, mid), 1, len(hx) - 1))


def _hull_slope(y: np.ndarray, h: np.ndarray) -> float:
    """Slope of the lower hull ``h`` of ``(i, y_i)`` at the mean index."""
    e = _spanning_edge(h, 0.5 * (len(y) - 1))
    a, b = h[e - 1], h[e]
    return float((y[b] - y[a]) / (b - a))


def _blocks(t: np.ndarray, block_s: float) -> np.ndarray:
    """Row bounds of consecutive blocks of ``block_s`` of receive time: a backlog delivered in
    a burst (many rows in little time) fills few blocks, so it cannot outvote the rest."""
    edges = np.searchsorted(t, t[0] + block_s * np.arange(1, int((t[-1] - t[0]) / block_s) + 1))
    return np.unique(np.concatenate([[0], edges, [len(t)]]))


def block_hulls(t: np.ndarray, block_s: float = PERIOD_BLOCK_S):
    """``(slopes, Δi, Δt)``: the support slope (s per sample) of every block of ``block_s`` of
    receive time with at least 8 rows (positive ones only), and the edges of every block's
    lower convex hull of ``(i, t_i)`` (pairs of rows that arrived with less delay than every
    row between them)."""
    t = np.asarray(t, np.float64)
    slopes, di, dt = [], [np.zeros(0)], [np.zeros(0)]
    bounds = _blocks(t, block_s)
    for a, b in zip(bounds[:-1], bounds[1:]):
        if b - a < 2:
            continue
        y = t[a:b] - t[a]
        h = _lower_hull(y)
        di.append(np.diff(h).astype(np.float64))
        dt.append(np.diff(y[h]))
        if b - a >= 8:
            slopes.append(_hull_slope(y, h))
    s = np.asarray(slopes, np.float64)
    return s[s > 0], np.concatenate(di), np.concatenate(dt)


def _loss_cost(dt: np.ndarray, di: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Per candidate period (rows of ``T``) the summed cost of the edges, step 1b of the module
    docstring: ``min(C, min_{k ≥ 0} [(Δt/T − Δi − k)² / 2σ² + λ k])``."""
    r0 = dt[None, :] / T[:, None] - di[None, :]
    k1 = np.maximum(np.floor(r0), 0.0)
    inv = 0.5 / LOSS_SIGMA**2
    e = np.minimum((r0 - k1) ** 2 * inv + LOSS_COST * k1, (r0 - k1 - 1.0) ** 2 * inv + LOSS_COST * (k1 + 1.0))
    return np.minimum(e, LOSS_OUTLIER).sum(axis=1)


def steady_period(t: np.ndarray, block_s: float = PERIOD_BLOCK_S) -> float:
    """``T̂`` (s), step 1 of the module docstring: the median of the blocks' support slopes
    (1a), refined by the lost-sample count of every hull edge (1b)."""
    t = np.asarray(t, np.float64)
    mean = (t[-1] - t[0]) / (len(t) - 1)
    slopes, di, dt = block_hulls(t, block_s)
    if slopes.size == 0:
        return float(mean)
    T0 = float(np.median(slopes))
    ok = dt >= 0.5 * T0 * di  # not an edge inside a backlog drained faster than the sensor samples
    di, dt = di[ok], dt[ok]
    if di.size == 0:
        return T0
    # the grid resolves edges of up to SEARCH_ROWS rows (its step is 1/10 of such an edge's
    # σ/Δi); longer ones (a fast sensor over 1 s blocks) join the refinement, doubling the
    # length each time, as the period gets precise enough to count their lost samples
    short = di <= SEARCH_ROWS
    dis, dts = (di[short], dt[short]) if short.any() else (di, dt)
    if dis.size > MAX_EDGES:  # a long recording: an even subset for the search, all for the refinement
        sub = np.linspace(0, dis.size - 1, MAX_EDGES).astype(int)
        dis, dts = dis[sub], dts[sub]
    grid = T0 * np.exp(np.arange(np.log(PERIOD_SEARCH[0]), np.log(PERIOD_SEARCH[1]), PERIOD_GRID))
    cost = np.concatenate([_loss_cost(dts, dis, grid[s:s + 128]) for s in range(0, grid.size, 128)])
    T = float(grid[int(np.argmin(cost))])
    lim = max(float(dis.max()), 1.0)
    while True:
        use = di <= lim
        k = np.maximum(np.round(dt[use] / T - di[use]), 0.0)
        inl = np.abs(dt[use] / T - di[use] - k) < 3.0 * LOSS_SIGMA
        if inl.any():
            T = float(dt[use][inl].sum() / (di[use][inl] + k[inl]).sum())
        if lim >= di.max():
            return T
        lim *= 2.0


def _stamps(t, who: str) -> np.ndarray:
    """``t`` as float64 if it is a 1-D array of at least 3 finite, strictly increasing stamps,
    else a ValueError naming ``who``."""
    t = np.asarray(t, np.float64)
    if t.ndim != 1 or t.size < 3:
        raise ValueError(f"{who} needs a 1-D array of at least 3 time stamps, got shape {t.shape}")
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise ValueError(f"{who} needs finite, strictly increasing time stamps")
    return t


def steady_clock(t, window_s: float = WINDOW_S, period_block_s: float = PERIOD_BLOCK_S) -> SteadyClock:
    """Sample times of a steadily sampled stream from its receive times ``t`` (s, increasing);
    see the module docstring. Needs at least 3 samples."""
    t = _stamps(t, "steady_clock")
    if not window_s > 0 or not period_block_s > 0:
        raise ValueError(f"window_s and period_block_s must be > 0, got {window_s}, {period_block_s}")
    T = steady_period(t, period_block_s)
    n = t.size
    m = max(int(round(window_s / T)), 1)
    idx = np.arange(n, dtype=np.float64)
    x = np.concatenate([t - idx * T, np.full(m, np.inf)])
    fwd = np.lib.stride_tricks.sliding_window_view(x, m + 1).min(axis=1)  # min over j in [i, i + m]
    tau = fwd + idx * T
    eps = MIN_STEP * T
    tau = np.maximum.accumulate(tau - idx * eps) + idx * eps
    return SteadyClock(t=tau, period_s=T, delay=t - tau, window_s=float(window_s))


class CounterError(ValueError):
    """A sample counter that is not one: ``row`` (0-based) and ``reason`` say where and why."""

    def __init__(self, row: int | None, reason: str):
        super().__init__(f"sample counter: {'' if row is None else f'row {row}: '}{reason}")
        self.row, self.reason = row, reason


def unwrap_counter(seq, modulus: int | None = None) -> np.ndarray:
    """A sample counter as an increasing sample index from 0: each step ``(c_{i+1} − c_i) mod M``
    (``M`` = ``modulus``; else, where the counter wraps, the least power of 2 or of 10 above its
    largest count: 256 for 0…255, 1000 for 0…999). A step of 0 mod ``M`` (a repeated count) or a non-integer count is a ValueError
    naming the row; a step of ``k > 1`` is ``k − 1`` samples lost."""
    c = np.asarray(seq, np.float64)
    if c.ndim != 1 or c.size < 2:
        raise CounterError(None, f"needs a 1-D array of at least 2 values, got shape {c.shape}")
    bad = np.flatnonzero(~np.isfinite(c) | (c < 0) | (c != np.round(c)))
    if bad.size:
        raise CounterError(int(bad[0]), f"{float(c[bad[0]]):g} is not a count (an integer >= 0)")
    c = c.astype(np.int64)
    d = np.diff(c)
    if modulus is None and np.any(d <= 0):  # it wraps: at the least power of 2 or of 10 above its largest count
        top = int(c.max()) + 1
        modulus = min(int(2 ** np.ceil(np.log2(top))), int(10 ** np.ceil(np.log10(top))))
    elif modulus is not None and modulus <= c.max():
        k = int(np.argmax(c))
        raise CounterError(k, f"the count {int(c[k])} is not below the modulus {modulus}")
    if modulus:
        d = np.mod(d, int(modulus))
    rep = np.flatnonzero(d <= 0)
    if rep.size:
        k = int(rep[0]) + 1
        raise CounterError(k, f"repeats or goes back to the count before it ({int(c[k - 1])} -> {int(c[k])}"
                              f"{f', modulus {modulus}' if modulus else ''})")
    return np.concatenate([[0], np.cumsum(d)])


def _support_line(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """``(a, b)`` of the line under every point ``(x_i, y_i)`` (``x`` increasing) with the
    least total gap: the lower convex hull's edge that spans the mean ``x``."""
    h = _lower_hull(y, x)
    e = _spanning_edge(x[h], float(np.mean(x)))
    i, j = h[e - 1], h[e]
    b = (y[j] - y[i]) / (x[j] - x[i])
    return float(y[i] - b * x[i]), float(b)


def counter_clock(t, seq, modulus: int | None = None) -> SteadyClock:
    """Sample times from receive times ``t`` (s) and the sensor's own sample counter ``seq``
    (:func:`unwrap_counter`): ``τ_i = a + T c_i`` with ``(a, T)`` the lower support line of
    the points ``(c_i, t_i)`` over the whole recording (delays ``t_i − τ_i ≥ 0``, the least in
    total). Exact wherever samples at both ends of the hull edge arrived without delay: no
    lost sample has to be inferred (steps 1–2 of the module docstring are not needed)."""
    t = _stamps(t, "counter_clock")
    if np.size(seq) != t.size:
        raise ValueError(f"counter_clock needs as many counts as stamps, got {np.size(seq)} and {t.size}")
    c = unwrap_counter(seq, modulus).astype(np.float64)
    a, T = _support_line(c, t - t[0])
    if not T > 0:
        raise ValueError("sample counter: the stamps do not rise with the count (the lower support line is flat)")
    tau = t[0] + a + T * c
    tau = tau + min(float(np.min(t - tau)), 0.0)  # τ ≤ t everywhere (float rounding)
    return SteadyClock(t=tau, period_s=T, delay=t - tau, window_s=0.0, method="counter",
                       lost=int(c[-1] - (c.size - 1)))


def check_time_base(time_base: str) -> str:
    """``time_base`` if it is one of :data:`TIME_BASES`, else a ValueError naming them."""
    if time_base not in TIME_BASES:
        raise ValueError(f"time_base must be one of {', '.join(TIME_BASES)}, got {time_base!r}")
    return time_base


def lost_samples(t: np.ndarray, period_s: float) -> int:
    """Samples missing from a steady clock ``t``: ``round(Σ (Δt/T − 1))`` over its steps of at
    least ``T/2`` (the time the clock spans beyond one period a row; a start-up backlog left
    bunched, steps of ``T/4``, does not offset it; inside a stall the lost time is spread over
    fractional steps, so whole steps alone would miss it)."""
    steps = np.diff(np.asarray(t, np.float64)) / period_s
    return max(int(round(float(np.sum(steps[steps >= 0.5] - 1.0)))), 0)


def clock_extras(c: SteadyClock, stamps) -> dict:
    """What a re-timed recording's ``extras`` record: ``time_base`` (the method, period,
    delays, window, and the samples lost: sample periods of the span with no row) and
    ``t_stamps`` (the stamps as read)."""
    n = c.t.size
    lost = lost_samples(c.t, c.period_s) if c.lost is None else c.lost
    info = {"method": c.method, "period_s": c.period_s, "delay_mean_s": float(np.mean(c.delay)),
            "delay_max_s": float(np.max(c.delay)), "window_s": c.window_s, "lost_samples": lost,
            "lost_fraction": lost / (n - 1 + lost)}
    return {"time_base": info, "t_stamps": np.asarray(stamps, np.float64)}


def apply_time_base(rec, time_base: str = "auto"):
    """``rec`` as ``time_base`` asks: ``"stamps"`` as it is, ``"steady"`` re-timed
    (:func:`retime`), ``"auto"`` re-timed when its stamps arrive in bursts
    (:func:`acs_jax.io.validate.time_base_bursts`). A recording its loader already re-timed
    (``extras["time_base"]``) is returned as it is. Where the recording carries a sample
    counter (``extras["seq"]``, a CSV ``seq`` column) the clock comes from it."""
    from acs_jax.io.validate import time_base_bursts

    if check_time_base(time_base) == "stamps" or "time_base" in rec.extras or rec.n < 3:
        return rec
    if time_base == "steady" or time_base_bursts(rec.t) is not None:
        return retime(rec)
    return rec


def retime(rec, window_s: float = WINDOW_S):
    """``rec`` on its steady clock (:func:`steady_clock`, or :func:`counter_clock` where
    ``extras["seq"]`` holds the sensor's sample counter): the rows keep their data, the time
    stamps become sample times (starting where the first did), ``extras["t_stamps"]`` keeps
    the stamps as read (``acs-jax estimate`` writes its rows at them), ``extras["time_base"]``
    says what was done and ``extras["warnings"]`` gets a line a user sees."""
    from acs_jax.io.validate import BURST_WARNING, add_warning

    seq = rec.extras.get("seq")
    if seq is not None:
        c = counter_clock(rec.t, seq, rec.extras.get("seq_modulus"))
    else:
        c = steady_clock(rec.t, window_s)
    t = c.t - c.t[0] + float(rec.t[0])
    new = clock_extras(c, rec.t)
    kept = [w for w in rec.extras.get("warnings", ()) if BURST_WARNING not in w]  # answered by the re-timing
    out = replace(rec, t=t, extras={**rec.extras, **new, "warnings": kept})
    add_warning(out, retime_note(rec.source or rec.name, new["time_base"]))
    return out


def retime_note(where: str, info: dict) -> str:
    """The line a user sees about a re-timing (``info``: :func:`clock_extras`'s ``time_base``)."""
    lost = info.get("lost_samples", 0)
    gaps = f"; {lost} samples lost ({100 * info['lost_fraction']:.1f} %)" if lost else ""
    how = " (from its sample counter)" if info.get("method") == "counter" else ""
    return (f"{where}: re-timed on a steady sample clock{how} of {1e3 * info['period_s']:.2f} ms "
            f"({1.0 / info['period_s']:.1f} Hz; receive delays mean {1e3 * info['delay_mean_s']:.0f} ms, max "
            f"{1e3 * info['delay_max_s']:.0f} ms{gaps}); --time-base stamps keeps the stamps as they are")
