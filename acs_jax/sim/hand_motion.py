"""Simulated fast hand-moved motion (issue 15): quick turns about any axis at the end of a
forearm, in a clean or a ferrous field, at the rates of the recordings the issue was checked on.

The issue's unseen recordings include fast hand-moved chains (gyro 99th percentile
4–11 rad/s) at 40, 90, 107 and 125 Hz, in fields from clean to strongly disturbed. Nothing in
``../shared`` moves like that at those rates, so this module simulates it (the scenarios of
:mod:`acs_jax.sim.disturbances` turn at under 2 rad/s):

* **Motion** (:func:`hand_motion`): 3 s at rest, then minimum-jerk turns about a random body
  axis by 40–110° in 0.3–0.8 s (peak rate 1.875 θ/T: up to ≈ 11 rad/s), each about a centre
  0.05–0.4 m from the sensor (so the accelerometer reads ``α × r + ω × (ω × r)`` beside
  gravity: up to ≈ 4 g); after 30 % of the turns a slower move back to within 20° of level,
  after 40 % a pause of 0.05–0.6 s.
* **Field**: ``hand_clean`` the undisturbed 50 µT, dip 53°; ``hand_ferrous`` adds from 25 % to
  75 % of the time the offset of :mod:`acs_jax.sim.disturbances`' ``ferrous_surroundings``
  (:func:`~acs_jax.sim.disturbances.ferrous_offset`: RMS 0.4 ‖h‖/√3 per axis, τ = 3 s).

:func:`hand_recordings` reads the motion with a randomly drawn BMI088 + BMM150 unit
(±1000 °/s: no clipping below 17 rad/s) at each requested rate, on a steady sample clock
(:func:`acs_jax.sim.sensors.output_samples`), the magnetometer as after a calibration with the
unit's true hard/soft iron. Samples from 3 s on are evaluated.
"""

from __future__ import annotations

import numpy as np

__all__ = ["HAND_SCENARIOS", "HAND_RATES", "hand_motion", "hand_ideal", "hand_recordings"]

HAND_SCENARIOS = ("hand_clean", "hand_ferrous")
HAND_RATES = (40.0, 90.0, 107.0, 125.0)  # Hz: the unseen recordings
_SEED_BASE = 5000  # motion seeds 5000 + 100 · index(kind) + seed: disjoint from the disturbance scenarios'


def hand_motion(seconds: float, rng, sim_hz: float = 600.0):
    """The :class:`~acs_jax.sim.trajectory.Trajectory` of a fast hand-moved sensor (module
    docstring), ``seconds`` long at ``sim_hz``."""
    from acs_jax.io.quat_np import to_rpy
    from acs_jax.sim.trajectory import Trajectory, np_quat_from_rpy

    tr = Trajectory(sim_hz, np_quat_from_rpy(0.0, 0.0, rng.uniform(-np.pi, np.pi)))
    tr.hold(3.0)
    while tr.n / sim_hz < seconds - 2.0:
        axis = rng.normal(size=3)
        angle = np.radians(rng.uniform(40.0, 110.0)) * rng.choice([-1.0, 1.0])
        arm = rng.normal(size=3)
        arm *= rng.uniform(0.05, 0.4) / np.linalg.norm(arm)
        tr.move(axis, angle, rng.uniform(0.3, 0.8), lever_arm=arm)
        if rng.random() < 0.3:  # back towards level, heading kept
            yaw = float(to_rpy(tr.current)[2])
            tr.move_to(np_quat_from_rpy(*np.radians(rng.uniform(-20.0, 20.0, 2)), yaw), rng.uniform(0.4, 1.0))
        if rng.random() < 0.4:
            tr.hold(rng.uniform(0.05, 0.6))
    tr.hold(max(seconds - tr.n / sim_hz, 0.1))
    return tr


def hand_ideal(kind: str, seconds: float, seed: int, sim_hz: float = 600.0):
    """Ideal motion of scenario ``kind`` (:data:`HAND_SCENARIOS`) with its field in ``mag``."""
    from acs_jax.sim.disturbances import SIM_FIELD, ferrous_offset
    from acs_jax.sim.ideal import IdealMotion
    from acs_jax.sim.trajectory import geomagnetic_field, np_quat_rotate_inv

    if kind not in HAND_SCENARIOS:
        raise KeyError(f"{kind!r}: not one of {', '.join(HAND_SCENARIOS)}")
    rng = np.random.default_rng(_SEED_BASE + 100 * HAND_SCENARIOS.index(kind) + seed)
    h = geomagnetic_field(*SIM_FIELD)
    ideal = hand_motion(seconds, rng, sim_hz).build(kind, h)
    t, q = ideal.t, ideal.quat
    B = np.zeros((len(t), 3))
    if kind == "hand_ferrous":
        B = ferrous_offset(t, seconds, h, rng, sim_hz)
    return IdealMotion(t=t, quat=q, gyr=ideal.gyr, acc=ideal.acc, mag=np_quat_rotate_inv(q, h[None] + B),
                       temp=ideal.temp, name=f"{kind}_s{seed}", eval_mask=t >= 3.0, extras=ideal.extras)


def _register():
    """Both scenarios in ``acs-jax simulate`` (``--rate`` reads them at any rate on a steady clock)."""
    from acs_jax.sim.scenarios import scenario

    summaries = {"hand_clean": "benchmark: fast hand-moved sensor (turns of 40-110 deg in 0.3-0.8 s, lever arm "
                               "0.05-0.4 m), undisturbed field",
                 "hand_ferrous": "benchmark: fast hand-moved sensor, ferrous surroundings from 25 % to 75 % of the time"}
    for kind, text in summaries.items():
        def make(seconds: float | None = None, seed: int = 0, sim_hz: float = 600.0, _kind=kind):
            return hand_ideal(_kind, 60.0 if seconds is None else float(seconds), seed, float(sim_hz))
        scenario(kind, text, 60.0)(make)


_register()


def hand_recordings(seeds, rates=HAND_RATES, seconds: float = 60.0, kinds=HAND_SCENARIOS):
    """Simulated recordings ``(Recording, [group])`` of every scenario in ``kinds``, for each
    seed and rate (Hz): one BMI088 + BMM150 unit per (scenario, seed), the same motion read at
    every rate (:func:`acs_jax.sim.disturbances.unit_recordings`). Group labels
    ``sim/<kind>/<rate>Hz``; names ``<kind>_s<seed>@<rate>Hz``."""
    from acs_jax.sim.disturbances import unit_recordings

    return unit_recordings(lambda kind, seed: hand_ideal(kind, seconds, seed), HAND_SCENARIOS, kinds, seeds, rates,
                           key_base=_SEED_BASE)
