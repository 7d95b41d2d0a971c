"""The paper's verification experiments (docs/PAPER.md §6) as scenarios.

All motions are minimum-jerk (:mod:`acs_jax.sim.trajectory`), so gyro, accelerometer and
quaternion agree exactly. Angles are in the ENU convention of :mod:`acs_jax.rotation`
(roll about body x, pitch about body y, yaw counter-clockwise about up). Sections
(``extras["sections"]``) name the segments the paper's figures are read from; each
experiment starts with 10 s at rest (the filter's coarse alignment).

Common options: ``sim_hz`` (Hz), ``field`` ``(intensity µT, inclination °, declination °)``
(default Seoul, :data:`~acs_jax.sim.trajectory.SEOUL_FIELD`), ``temp`` (°C).
"""

from __future__ import annotations

import numpy as np

from acs_jax.sim.ideal import IdealMotion
from acs_jax.sim.scenarios import scenario
from acs_jax.sim.trajectory import SEOUL_FIELD, Trajectory, geomagnetic_field

__all__ = ["paper_static", "paper_roll_step", "paper_pitch_steps", "paper_centripetal", "paper_yaw"]

_D2R = np.pi / 180.0
_REST = 10.0  # s at rest before any motion


def _field(field):
    return geomagnetic_field(*(SEOUL_FIELD if field is None else field))


def _rest_of(seconds, default, used):
    """Duration of the final hold so the run lasts ``seconds`` (or ``default``) in total."""
    total = default if seconds is None else float(seconds)
    return max(total - used, 1.0)


@scenario("paper_static", "paper §6: ~1100 s level and still (roll/pitch stability, gyro-only yaw drift)",
          default_seconds=1100.0)
def paper_static(seconds: float | None = None, seed: int = 0, sim_hz: float = 500.0, warmup_c: float = 3.0,
                 tilt_deg=(0.0, 0.0), field=None, temp: float = 25.0) -> IdealMotion:
    """Level table; the unit warms by ``warmup_c`` °C (time constant 300 s) as after power-on."""
    seconds = 1100.0 if seconds is None else float(seconds)
    from acs_jax.sim.trajectory import np_quat_from_rpy

    tr = Trajectory(sim_hz, np_quat_from_rpy(tilt_deg[0] * _D2R, tilt_deg[1] * _D2R, 0.0))
    tr.hold(seconds, "static", {"up_body": [0.0, 0.0, 1.0]})
    return tr.build("paper_static", _field(field), lambda t: temp + warmup_c * (1.0 - np.exp(-t / 300.0)))


@scenario("paper_roll_step", "paper §6: roll step to -30 deg (vs Xsens MTi: within 1.5 deg)", default_seconds=60.0)
def paper_roll_step(seconds: float | None = None, seed: int = 0, sim_hz: float = 500.0, roll_deg: float = -30.0,
                    move_s: float = 2.0, field=None, temp: float = 25.0) -> IdealMotion:
    tr = Trajectory(sim_hz)
    tr.hold(_REST, "initial")
    tr.move([1, 0, 0], roll_deg * _D2R, move_s, "step_motion")
    tr.hold(_rest_of(seconds, 60.0, _REST + move_s), "step", {"roll_deg": roll_deg})
    return tr.build("paper_roll_step", _field(field), temp)


@scenario("paper_pitch_steps", "paper §6: pitch -10 deg, then +10 deg, then back to 0", default_seconds=80.0)
def paper_pitch_steps(seconds: float | None = None, seed: int = 0, sim_hz: float = 500.0, hold_s: float = 20.0,
                      move_s: float = 2.0, field=None, temp: float = 25.0) -> IdealMotion:
    tr = Trajectory(sim_hz)
    tr.hold(_REST, "initial")
    targets = [-10.0, 10.0, 0.0]
    prev = 0.0
    used = _REST
    for k, p in enumerate(targets):
        tr.move([0, 1, 0], (p - prev) * _D2R, move_s)
        last = k == len(targets) - 1
        h = _rest_of(seconds, 80.0, used + move_s) if last else hold_s
        tr.hold(h, f"step_{p:+.0f}", {"pitch_deg": p})
        used += move_s + h
        prev = p
    return tr.build("paper_pitch_steps", _field(field), temp)


@scenario("paper_centripetal", "paper §6: roll 30 deg, then 60 deg/s on a rate table 15 cm off-axis (w^2 r)",
          default_seconds=90.0)
def paper_centripetal(seconds: float | None = None, seed: int = 0, sim_hz: float = 500.0, roll_deg: float = 30.0,
                      rate_dps: float = 60.0, radius_m: float = 0.15, ramp_s: float = 2.0, field=None,
                      temp: float = 25.0) -> IdealMotion:
    """The sensor sits ``radius_m`` from the table axis along its own x axis (radial, level:
    the roll is about x) and is rolled by ``roll_deg``; the table then turns about the
    vertical. Specific force during the spin: ``g`` plus ``−ω² r`` toward the axis
    (0.164 m/s² at 60 °/s, 15 cm) plus ``ω̇ × r`` during the ramps."""
    tr = Trajectory(sim_hz)
    tr.hold(_REST, "initial")
    tr.move([1, 0, 0], roll_deg * _D2R, 2.0, "roll_motion")
    tr.hold(8.0, "rolled", {"roll_deg": roll_deg})
    used = _REST + 2.0 + 8.0 + 2 * ramp_s + 8.0
    spin_s = _rest_of(seconds, 90.0, used)
    tr.spin([0, 0, 1], rate_dps * _D2R, spin_s, ramp_s, "rotation", {"rate_dps": rate_dps, "radius_m": radius_m},
            lever_arm=[radius_m, 0.0, 0.0])
    tr.hold(8.0, "after")
    return tr.build("paper_centripetal", _field(field), temp)


@scenario("paper_yaw", "paper §6: level +90 deg and -90 deg yaw turns (vs Xsens MTx: 1.2 / 1.4 deg)",
          default_seconds=110.0)
def paper_yaw(seconds: float | None = None, seed: int = 0, sim_hz: float = 500.0, hold_s: float = 20.0,
              move_s: float = 3.0, field=None, temp: float = 25.0) -> IdealMotion:
    """0 → +90° (hold) → 0 (hold) → −90° (hold) → 0 (hold), yaw about up (ENU: +90° turns
    the nose from east to north, i.e. left)."""
    tr = Trajectory(sim_hz)
    tr.hold(_REST, "initial")
    seq = [(90.0, "plus90"), (-90.0, "zero_1"), (-90.0, "minus90"), (90.0, "zero_2")]
    used = _REST
    for k, (d, name) in enumerate(seq):
        tr.move_earth([0, 0, 1], d * _D2R, move_s)
        h = _rest_of(seconds, 110.0, used + move_s) if k == len(seq) - 1 else hold_s
        tr.hold(h, name)
        used += move_s + h
    return tr.build("paper_yaw", _field(field), temp)
