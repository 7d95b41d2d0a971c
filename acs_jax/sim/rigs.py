"""Calibration test rigs as :class:`~acs_jax.sim.ideal.IdealMotion` generators (scenarios).

Each ``make(seconds, seed, **options)`` returns the ideal motion with annotations in
``extras`` for the calibration procedures:

* ``sections``: ``[name, start, stop]`` sample ranges (half-open; the sensor model
  re-indexes them to its output samples), one per static pose or constant-rate spin;
* ``section_info``: one dict per section: ``kind`` (``"static"`` | ``"rate"`` | ``"move"``),
  for static poses ``up_body`` (the body-frame unit vector pointing up, so the true
  specific force is ``g · up_body``), for spins ``rate_body`` (rad/s, body frame) and
  ``rate_dps`` (the commanded table rate, °/s, positive = counter-clockwise seen from above).

Common options: ``sim_hz`` (simulation rate, Hz), ``field`` ``(intensity µT, inclination °,
declination °)`` of the local geomagnetic field, ``temp`` (°C). Earth rotation is not
simulated (low-cost gyros cannot sense it, docs/PAPER.md §4).
"""

from __future__ import annotations

import numpy as np

from acs_jax.sim.ideal import IdealMotion
from acs_jax.sim.scenarios import scenario
from acs_jax.sim.trajectory import SEOUL_FIELD, Trajectory, geomagnetic_field, np_quat_from_rpy, np_quat_mul

__all__ = ["pose_up", "static", "six_position", "rate_table", "temperature_sweep", "multipose", "AXIS_POSES"]

_D2R = np.pi / 180.0

# body axis pointing up -> (roll, pitch) in rad of a pose with that axis up (yaw 0)
AXIS_POSES = {
    "+z": (0.0, 0.0), "-z": (np.pi, 0.0),
    "+x": (0.0, -np.pi / 2), "-x": (0.0, np.pi / 2),
    "+y": (np.pi / 2, 0.0), "-y": (-np.pi / 2, 0.0),
}
_AXIS_VEC = {"+x": [1, 0, 0], "-x": [-1, 0, 0], "+y": [0, 1, 0], "-y": [0, -1, 0], "+z": [0, 0, 1], "-z": [0, 0, -1]}


def pose_up(axis: str, yaw: float = 0.0) -> np.ndarray:
    """Body→ENU quaternion with the body axis ``axis`` (``"+x"``, ``"-z"``, …) pointing up."""
    r, p = AXIS_POSES[axis]
    return np_quat_from_rpy(r, p, yaw)


def _field(field):
    return geomagnetic_field(*(SEOUL_FIELD if field is None else field))


def _up_info(q) -> list[float]:
    """Body-frame unit vector pointing up at orientation ``q``."""
    from acs_jax.sim.trajectory import np_quat_rotate_inv

    return [float(v) for v in np_quat_rotate_inv(np.asarray(q), np.array([0.0, 0.0, 1.0]))]


@scenario("static", "level static table (noise, bias and Allan-deviation studies)", default_seconds=60.0)
def static(seconds: float | None = None, seed: int = 0, sim_hz: float = 500.0, tilt_deg=(0.0, 0.0),
           field=None, temp: float = 25.0) -> IdealMotion:
    """Still on a table tilted by ``tilt_deg`` = (roll, pitch) in degrees (default level)."""
    seconds = 60.0 if seconds is None else float(seconds)
    q0 = np_quat_from_rpy(tilt_deg[0] * _D2R, tilt_deg[1] * _D2R, 0.0)
    tr = Trajectory(sim_hz, q0)
    tr.hold(seconds, "static", {"up_body": _up_info(q0)})
    return tr.build("static", _field(field), temp)


@scenario("six_position", "six-position test: each axis up and down, static, rotations between (docs/PAPER.md §3)",
          default_seconds=None)
def six_position(seconds: float | None = None, seed: int = 0, sim_hz: float = 500.0, hold_s: float = 10.0,
                 move_s: float = 3.0, field=None, temp: float = 25.0) -> IdealMotion:
    """Poses ``+z, -z, +x, -x, +y, -y`` up, ``hold_s`` each (or ``seconds`` split evenly)."""
    order = ["+z", "-z", "+x", "-x", "+y", "-y"]
    if seconds is not None:
        hold_s = max((float(seconds) - 5 * move_s) / 6.0, 0.5)
    tr = Trajectory(sim_hz, pose_up(order[0]))
    for i, ax in enumerate(order):
        if i:
            tr.move_to(pose_up(ax), move_s)
        tr.hold(hold_s, f"{ax}_up", {"up_body": _AXIS_VEC[ax], "axis": ax})
    return tr.build("six_position", _field(field), temp)


@scenario("rate_table", "single-axis rate table: +/-100 deg/s about each body axis, static segments between",
          default_seconds=None)
def rate_table(seconds: float | None = None, seed: int = 0, sim_hz: float = 500.0, rate_dps: float = 100.0,
               turns: float = 2.0, static_s: float = 5.0, ramp_s: float = 1.0, move_s: float = 3.0,
               axes: str = "xyz", field=None, temp: float = 25.0) -> IdealMotion:
    """For each axis: mount it vertical (``+a`` up), rest, spin ``+rate`` for ``turns`` full
    turns, rest, spin ``−rate``, rest. ``seconds`` (if given) sets the spin duration instead."""
    spin_s = turns * 360.0 / abs(rate_dps)
    if seconds is not None:
        per_axis = float(seconds) / len(axes)
        spin_s = max((per_axis - 3 * static_s - 4 * ramp_s - move_s) / 2.0, 0.5)
    W = rate_dps * _D2R
    tr = Trajectory(sim_hz, pose_up("+" + axes[0]))
    for i, a in enumerate(axes):
        if i:
            tr.move_to(pose_up("+" + a), move_s)
        up = _AXIS_VEC["+" + a]
        tr.hold(static_s, f"static_{a}", {"up_body": up})
        tr.spin([0, 0, 1], W, spin_s, ramp_s, f"{a}_plus", {"rate_dps": rate_dps, "axis": a})
        tr.hold(static_s, f"static_{a}_mid", {"up_body": up})
        tr.spin([0, 0, 1], -W, spin_s, ramp_s, f"{a}_minus", {"rate_dps": -rate_dps, "axis": a})
        tr.hold(static_s, f"static_{a}_end", {"up_body": up})
    return tr.build("rate_table", _field(field), temp)


@scenario("temperature_sweep", "static level unit warming up in a chamber (bias/scale vs temperature)",
          default_seconds=600.0)
def temperature_sweep(seconds: float | None = None, seed: int = 0, sim_hz: float = 100.0, t_start: float = 10.0,
                      t_end: float = 50.0, tau_s: float | None = None, field=None) -> IdealMotion:
    """Level and still while ``T(t) = T_end + (T_start − T_end) exp(−t/τ)`` (warm-up),
    ``τ = seconds/4`` by default; ``extras["temp_profile"]`` names the model."""
    seconds = 600.0 if seconds is None else float(seconds)
    tau = seconds / 4.0 if tau_s is None else float(tau_s)
    tr = Trajectory(sim_hz)
    tr.hold(seconds, "static", {"up_body": [0.0, 0.0, 1.0]})
    return tr.build("temperature_sweep", _field(field), lambda t: t_end + (t_start - t_end) * np.exp(-t / tau),
                    extras={"temp_profile": f"T = {t_end} + ({t_start} - {t_end}) exp(-t/{tau})"})


def _rot_to_up(d) -> np.ndarray:
    """Quaternion (body→ENU) turning the body unit vector ``d`` onto up (shortest rotation)."""
    d = np.asarray(d, float) / np.linalg.norm(d)
    z = np.array([0.0, 0.0, 1.0])
    c = float(d @ z)
    ax = np.cross(d, z)
    s = np.linalg.norm(ax)
    if s < 1e-9:
        return np.array([1.0, 0.0, 0.0, 0.0]) if c > 0 else np.array([0.0, 1.0, 0.0, 0.0])
    ang = np.arctan2(s, c)
    return np.concatenate([[np.cos(ang / 2)], np.sin(ang / 2) * ax / s])


@scenario("multipose", "hand-placed multi-position session: >= 12 static poses joined by rotations (no rate table)",
          default_seconds=None)
def multipose(seconds: float | None = None, seed: int = 0, sim_hz: float = 200.0, n_poses: int = 14,
              hold_s: float = 5.0, move_s: float = 2.0, jitter_deg: float = 10.0, field=None,
              temp: float = 25.0) -> IdealMotion:
    """Poses: the six faces and the eight cube corners up (``n_poses`` ≥ 12 of them, then
    random directions), each perturbed by up to ``jitter_deg`` and given a random heading
    (seeded), held ``hold_s``; ``seconds`` (if given) sets ``hold_s``."""
    if n_poses < 12:
        raise ValueError(f"multipose: n_poses must be >= 12, got {n_poses}")
    rng = np.random.default_rng(seed)
    dirs = [np.array(v, float) for v in _AXIS_VEC.values()]
    dirs += [np.array([sx, sy, sz], float) / np.sqrt(3) for sx in (1, -1) for sy in (1, -1) for sz in (1, -1)]
    while len(dirs) < n_poses:
        v = rng.normal(size=3)
        dirs.append(v / np.linalg.norm(v))
    dirs = dirs[:n_poses]
    order = [0] + list(1 + rng.permutation(n_poses - 1))
    if seconds is not None:
        hold_s = max((float(seconds) - (n_poses - 1) * move_s) / n_poses, 0.5)
    poses = []
    for i in order:
        d = dirs[i] + rng.normal(scale=np.sin(jitter_deg * _D2R) / np.sqrt(3), size=3)
        q_up = _rot_to_up(d)
        yaw = rng.uniform(-np.pi, np.pi)
        qz = np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])
        poses.append(np_quat_mul(qz, q_up))
    tr = Trajectory(sim_hz, poses[0])
    for k, q in enumerate(poses):
        if k:
            tr.move_to(q, move_s)
        tr.hold(hold_s, f"pose_{k:02d}", {"up_body": _up_info(tr.current)})
    return tr.build("multipose", _field(field), temp)
