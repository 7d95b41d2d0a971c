"""Simulated magnetic disturbances (issue 15): four scenarios, any output rate, any seed.

The motion (:func:`_motion`): 3 s at rest, then random minimum-jerk turns about the vertical
(±30–180°) and tilts (roll/pitch to ±35°) with pauses, built at ``SIM_HZ`` = 600 Hz by
:class:`acs_jax.sim.trajectory.Trajectory` in a field of 50 µT, dip 53°, declination 0
(magnetic north = the truth's north). The disturbance (:func:`sim_ideal`), added to the
earth-frame field ``h`` (or, for the attached magnet, to the body-frame reading):

* ``dipoles_passing``: walking along +x at 0.8 m/s past dipoles of 2–6 A·m² 0.25–0.5 m
  beside the path, every 7 m (:func:`dipole_field_uT`);
* ``ferrous_surroundings``: from 25 % to 75 % of the time a smooth random offset of RMS
  0.4 ‖h‖/√3 per axis (two-pole low-pass, τ = 3 s);
* ``field_step``: at half time the horizontal field turns by ±40° (norm and dip unchanged);
* ``magnet_attached``: from a third of the time a 25 µT body-frame offset (0.5 s ramp).

Samples from 3 s on are evaluated. :func:`disturbance_recordings` turns the ideal motion
into recordings of a randomly drawn BMI088 + BMM150 unit at the requested rates.
(Moved here from ``benchmarks/generalisation.py``, which imports it, so that the tuner
can simulate the same scenarios with other seeds.)
"""

from __future__ import annotations

import numpy as np

__all__ = ["SIM_HZ", "SIM_FIELD", "SCENARIOS", "RATES", "sim_ideal", "dipole_field_uT", "disturbance_recordings",
           "smooth_noise", "ferrous_offset", "unit_recordings"]

SIM_HZ = 600.0
SIM_FIELD = (50.0, 53.0, 0.0)  # µT, inclination, declination 0: magnetic north = the truth's north
SCENARIOS = ("dipoles_passing", "ferrous_surroundings", "field_step", "magnet_attached")
RATES = (50.0, 100.0, 300.0)  # Hz, output rates of the simulated units


def _motion(seconds: float, rng):
    """Rest 3 s, then random minimum-jerk turns about the vertical (±30-180°) and tilts
    (roll/pitch to ±35°) with pauses: a hand-held / vehicle-like motion with heading changes."""
    from acs_jax.sim.trajectory import Trajectory, np_quat_from_rpy, np_quat_mul

    tr = Trajectory(SIM_HZ, np_quat_from_rpy(0.0, 0.0, rng.uniform(-np.pi, np.pi)))
    tr.hold(3.0)
    while tr.n / SIM_HZ < seconds - 4.0:
        c = rng.random()
        if c < 0.45:
            tr.move_earth([0, 0, 1], np.radians(rng.uniform(30, 180)) * rng.choice([-1, 1]), rng.uniform(1.5, 4.0))
        elif c < 0.8:
            from acs_jax.io.quat_np import to_rpy

            yaw = float(to_rpy(tr.current)[2])
            q = np_quat_mul(np_quat_from_rpy(0, 0, yaw),
                            np_quat_from_rpy(*np.radians(rng.uniform(-35, 35, 2)), 0.0))
            tr.move_to(q, rng.uniform(1.0, 3.0))
        tr.hold(rng.uniform(0.3, 2.0))
    tr.hold(max(seconds - tr.n / SIM_HZ, 0.1))
    return tr


def smooth_noise(n, rng, tau_s, fs=SIM_HZ, dims=3):
    """Zero-mean smooth random signal of ``n`` samples at ``fs`` Hz, unit RMS per axis (white
    noise through a two-pole low-pass of time constant ``tau_s``)."""
    a = np.exp(-1.0 / (tau_s * fs))
    x = rng.normal(size=(n, dims))
    for _ in range(2):
        y = np.empty_like(x)
        acc = np.zeros(dims)
        for k in range(n):
            acc = a * acc + (1 - a) * x[k]
            y[k] = acc
        x = y
    return x / np.sqrt(np.mean(x**2, axis=0))


def ferrous_offset(t, seconds: float, h, rng, fs: float = SIM_HZ):
    """Earth-frame field offset (µT, ``(len(t), 3)``) of steel surroundings entered from 25 % to
    75 % of ``seconds`` (1 s ramps): a smooth random offset of RMS 0.4 ‖h‖/√3 per axis
    (:func:`smooth_noise`, τ = 3 s, at ``fs``), ≈ 40 % of the field ``h``."""
    w = np.clip((t - 0.25 * seconds) / 1.0, 0, 1) * np.clip((0.75 * seconds - t) / 1.0, 0, 1)
    return 0.4 * np.linalg.norm(h) / np.sqrt(3) * smooth_noise(len(t), rng, 3.0, fs) * w[:, None]


def dipole_field_uT(p, pos, moment):
    """Field (µT) at points ``p`` (N, 3) m of a dipole of ``moment`` (A·m²) at ``pos``:
    ``B = μ0/4π (3 (m·r̂) r̂ − m)/|r|³`` (as :func:`acs_jax.sim.hexapod.convert.dipole_field_uT`,
    written out here so that this module does not import MuJoCo)."""
    r = p - pos
    d = np.linalg.norm(r, axis=1, keepdims=True)
    rh = r / d
    return 1e-7 * (3 * (rh @ moment)[:, None] * rh - moment) / d**3 * 1e6


def sim_ideal(kind: str, seconds: float, seed: int):
    """Ideal motion of scenario ``kind`` with its magnetic disturbance in ``mag``."""
    from acs_jax.sim.ideal import IdealMotion
    from acs_jax.sim.trajectory import geomagnetic_field, np_quat_rotate_inv

    rng = np.random.default_rng(1000 * SCENARIOS.index(kind) + seed)
    h = geomagnetic_field(*SIM_FIELD)
    ideal = _motion(seconds, rng).build(kind, h)
    t, q = ideal.t, ideal.quat
    n = len(t)
    B = np.zeros((n, 3))       # earth-frame disturbance (µT)
    bb = np.zeros((n, 3))      # body-frame hard-iron change (µT)
    if kind == "dipoles_passing":
        # walking along +x at 0.8 m/s past steel objects / motors 0.25-0.5 m beside the path
        p = np.column_stack([0.8 * t, np.zeros(n), np.zeros(n)])
        for x in np.arange(6.0, 0.8 * seconds, 7.0):
            d = rng.normal(size=3)
            pos = np.array([x, rng.uniform(0.25, 0.5) * rng.choice([-1, 1]), rng.uniform(-0.2, 0.2)])
            B += dipole_field_uT(p, pos, rng.uniform(2.0, 6.0) * d / np.linalg.norm(d))
    elif kind == "ferrous_surroundings":
        B = ferrous_offset(t, seconds, h, rng)
    elif kind == "field_step":
        # at half time the horizontal field turns by 40° (norm and dip unchanged) and stays
        ang = np.radians(40.0) * rng.choice([-1, 1]) * (t >= 0.5 * seconds)
        c, s = np.cos(ang), np.sin(ang)
        hr = np.column_stack([c * h[0] - s * h[1], s * h[0] + c * h[1], np.full(n, h[2])])
        B = hr - h
    elif kind == "magnet_attached":
        # at a third of the time a magnet gets fixed to the body: 25 µT body-frame offset (0.5 s ramp)
        d = rng.normal(size=3)
        ramp = np.clip((t - seconds / 3) / 0.5, 0, 1)
        bb = 25.0 * d / np.linalg.norm(d) * ramp[:, None]
    else:
        raise KeyError(kind)
    mag = np_quat_rotate_inv(q, h[None] + B) + bb
    mask = t >= 3.0
    return IdealMotion(t=t, quat=q, gyr=ideal.gyr, acc=ideal.acc, mag=mag, temp=ideal.temp, name=f"{kind}_s{seed}",
                       eval_mask=mask, extras=ideal.extras)


def _register():
    """The four scenarios in ``acs-jax simulate`` (the ideal motion and field; the sensor,
    rate and its hard/soft iron come from the CLI's ``--sensor``/``--rate``)."""
    from acs_jax.sim.scenarios import scenario

    summaries = {
        "dipoles_passing": "benchmark: random turns and tilts while walking past dipoles 0.25-0.5 m beside the path",
        "ferrous_surroundings": "benchmark: random turns and tilts, a slowly varying ~20 uT offset from 25 % to 75 % of the time",
        "field_step": "benchmark: random turns and tilts, the horizontal field turns by 40 deg at half time for good",
        "magnet_attached": "benchmark: random turns and tilts, a 25 uT body-fixed magnet from a third of the time on",
    }
    for kind, text in summaries.items():
        def make(seconds: float | None = None, seed: int = 0, _kind=kind):
            return sim_ideal(_kind, 60.0 if seconds is None else float(seconds), seed)
        scenario(kind, text, 60.0)(make)


_register()


def disturbance_recordings(seeds, rates=RATES, seconds: float = 60.0, kinds=SCENARIOS):
    """Simulated recordings ``(Recording, [group])`` of every scenario in ``kinds``, for each
    seed in ``seeds`` and each output rate in ``rates`` (Hz).

    One BMI088 + BMM150 unit is drawn per (scenario, seed) from
    ``jax.random.PRNGKey(seed + 17 · index(kind))`` (noise, bias, scale, misalignment,
    hard/soft iron), the motion and disturbance from ``numpy.random.default_rng(1000 ·
    index(kind) + seed)``: distinct seeds give distinct trials, so a tuner that draws its
    training seeds from another range (e.g. 100 …) never sees the benchmark's (0, 1, 2).
    The magnetometer is returned as after a calibration (the unit's true hard/soft iron
    removed): what remains is the scenario's disturbance. Group labels
    ``sim/<kind>/<rate>Hz``; names ``<kind>_s<seed>@<rate>Hz``.
    """
    return unit_recordings(lambda kind, seed: sim_ideal(kind, seconds, seed), SCENARIOS, kinds, seeds, rates)


def unit_recordings(make_ideal, scenarios, kinds, seeds, rates, key_base: int = 0):
    """``(Recording, [group])`` of ``make_ideal(kind, seed)`` (an :class:`~acs_jax.sim.ideal.IdealMotion`)
    for each kind, seed and rate: one BMI088 + BMM150 unit per (kind, seed), drawn from
    ``jax.random.PRNGKey(key_base + seed + 17 · scenarios.index(kind))``, read at every rate
    from the same motion; the magnetometer as after a calibration with the unit's true
    hard/soft iron (what remains is the scenario's field). Groups ``sim/<kind>/<rate>Hz``,
    names ``<ideal name>@<rate>Hz``."""
    import jax

    from acs_jax.sim.sensors import SensorModel

    model = SensorModel("bmi088")
    out = []
    for kind in kinds:
        for seed in seeds:
            ideal = make_ideal(kind, seed)
            key = jax.random.PRNGKey(key_base + seed + 17 * scenarios.index(kind))
            unit = model.draw(jax.random.fold_in(key, 1))
            M = np.asarray(unit.mag.M, np.float64)
            b = np.asarray(unit.mag.b, np.float64)
            for rate in rates:
                rec = model.corrupt(unit, ideal, jax.random.fold_in(key, int(rate)), rate_hz=rate)
                rec = rec.replace(mag=np.linalg.solve(M, (rec.mag - b).T).T, name=f"{ideal.name}@{rate:.0f}Hz")
                out.append((rec, [f"sim/{kind}/{rate:.0f}Hz"]))
    return out
