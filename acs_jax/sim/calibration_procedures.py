"""The paper's calibration procedures on a simulated unit (ACS_SPEC §3).

:func:`paper_calibration` simulates, with one unit's true errors, the two tests the paper
uses — the six-position test for the accelerometer (eq. 1) and the ±100 °/s single-axis
rate table for the gyro (eq. 2) — and fits them with :func:`acs_jax.calibration.accel.six_position`
and :func:`acs_jax.calibration.gyro.rate_table` — plus, as the paper cites for its compass,
a two-axis (horizontal-plane) magnetometer calibration from the rate table's level turns
about z (:func:`compass_2axis`). It is the ``calibrate=`` hook of
:func:`acs_jax.sim.paper.reproduce`, so the paper's experiments run on *estimated*, not true,
calibration, as they did on the real unit.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from acs_jax.calibration.accel import six_position
from acs_jax.calibration.gyro import rate_table
from acs_jax.calibration.model import Calibration

__all__ = ["section_means", "compass_2axis", "paper_calibration"]


def section_means(rec, kind: str, trim: float = 0.1):
    """Per-section means of ``gyr`` and ``acc`` over sections of ``kind`` (static|rate),
    dropping ``trim`` of each end; returns (names, infos, gyr_means, acc_means)."""
    names, infos, g, a = [], [], [], []
    for (name, start, stop), info in zip(rec.extras["sections"], rec.extras["section_info"]):
        if info.get("kind") != kind:
            continue
        n = stop - start
        s0, s1 = start + int(trim * n), stop - int(trim * n)
        names.append(name)
        infos.append(info)
        g.append(rec.gyr[s0:s1].mean(0))
        a.append(rec.acc[s0:s1].mean(0))
    return names, infos, np.asarray(g), np.asarray(a)


def compass_2axis(mag_xy) -> tuple[np.ndarray, np.ndarray]:
    """Two-axis compass calibration from level full turns: (offset (2,), M (2, 2)).

    Fits the ellipse ``A x² + B xy + C y² + D x + E y = 1`` to the horizontal readings by
    linear least squares, in coordinates centred on the mean reading and scaled by the spread
    (the plain fit is biased and ill-conditioned when the offset is large). Its centre ``c`` (``[2A B; B 2C] c = −[D; E]``) is the hard-iron
    offset (plus the cross-axis leak of the vertical field); with ``Q = [A B/2; B/2 C]`` the
    readings satisfy ``(m − c)ᵀ Q (m − c) = K`` (``K = 1 + cᵀ Q c``), so ``M = (Q/K)^(−1/2)``,
    scaled to ``det M = 1``, maps a circle onto them: ``m = M h + c``. A pure rotation of
    the horizontal axes is not observable from turns (it is a constant heading offset) and
    ``M`` is the symmetric solution."""
    m = np.asarray(mag_xy, np.float64)
    mu, sc = m.mean(0), float(np.std(m))  # fit in centred, scaled coordinates (well conditioned)
    x, y = ((m - mu) / sc).T
    A, B, C, D, E = np.linalg.lstsq(np.column_stack([x * x, x * y, y * y, x, y]), np.ones_like(x), rcond=None)[0]
    c = np.linalg.solve(np.array([[2 * A, B], [B, 2 * C]]), -np.array([D, E]))
    Q = np.array([[A, B / 2], [B / 2, C]])
    w, V = np.linalg.eigh(Q / (1.0 + c @ Q @ c))
    M = V @ np.diag(w ** -0.5) @ V.T
    return mu + sc * c, M / np.sqrt(np.linalg.det(M))


def paper_calibration(errors, spec, key, *, seconds_per_face: float = 10.0, compass: bool = True) -> Calibration:
    """Six-position (accelerometer) + rate-table (gyro) calibration of one simulated unit;
    ``compass``: also the two-axis magnetometer calibration (x/y offset and 2×2 soft iron, z untouched)
    from the level spins about z of the same rate-table run."""
    from acs_jax.sim.scenarios import get_scenario
    from acs_jax.sim.sensors import corrupt

    k1, k2 = jax.random.split(key)
    six = corrupt(errors, get_scenario("six_position").make(None, 0, sim_hz=spec.sim_rate_hz, hold_s=seconds_per_face), k1)
    names, infos, _, acc_means = section_means(six, "static")
    up = [i["up_body"] for i in infos]
    face_names = [("xyz"[int(np.argmax(np.abs(u)))] + ("_p" if max(u, key=abs) > 0 else "_a")) for u in up]
    acc = six_position(acc_means, face_names, g=float(six.extras.get("gravity", 9.81)), source="simulated six-position test")
    # The paper turns at ±100 °/s; its z gyro (XV-3500CB) has a ±100 °/s range, so a unit whose
    # scale factor is above 1 would clip there and the fit could not see its z scale. The
    # table therefore turns at 90 % of the smallest gyro range (90 °/s for the NESL-ARS unit).
    rng = np.asarray(spec.gyr.range, dtype=float) if hasattr(spec, "gyr") and hasattr(spec.gyr, "range") else np.array([np.deg2rad(100.0)])
    rate_dps = float(min(100.0, 0.9 * np.rad2deg(np.min(rng))))
    table = corrupt(errors, get_scenario("rate_table").make(None, 0, sim_hz=spec.sim_rate_hz, rate_dps=rate_dps), k2)
    _, infos_r, gyr_means, _ = section_means(table, "rate")
    rates = np.asarray([i["rate_body"] for i in infos_r])
    # add the static sections as zero-rate points (they pin the bias)
    _, _, gyr_static, _ = section_means(table, "static")
    gyr = rate_table(np.concatenate([rates, np.zeros_like(gyr_static)]), np.concatenate([gyr_means, gyr_static]),
                     base=acc.calibration)
    cal = gyr.calibration
    if not (compass and errors.has_mag and table.mag is not None):
        return cal
    spins = [(a, b) for (name, a, b), info in zip(table.extras["sections"], table.extras["section_info"])
             if info.get("kind") == "rate" and info.get("axis") == "z"]
    off, M2 = compass_2axis(np.concatenate([table.mag[a:b, :2] for a, b in spins]))
    M = np.eye(3)
    M[:2, :2] = M2
    dt = cal.mag_b.dtype
    return eqx.tree_at(lambda c: (c.mag_M, c.mag_b), cal,
                       (jnp.asarray(M, dt), jnp.asarray([off[0], off[1], 0.0], dt)))
