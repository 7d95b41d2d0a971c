"""Smooth, exactly consistent motion for rigs and experiments: a piecewise trajectory builder.

Every motion segment rotates the body about an axis fixed in the body frame, ``u``
(unit), by an angle profile ``θ(t)``::

    q(t) = q_start ⊗ exp(u θ(t))     ⇒   ω_b = u θ̇(t),   α_b = u θ̈(t)     (exact)

A rotation about an *earth*-fixed axis ``v`` (a rate table) is the same thing with
``u = R(q_start)ᵀ v``. Profiles are minimum-jerk (Flash & Hogan 1985), so rate and
angular acceleration are continuous::

    move:  θ = Θ (10 s³ − 15 s⁴ + 6 s⁵),            s = (t − t₀)/D ∈ [0, 1]
    ramp:  θ̇ = Ω (10 s³ − 15 s⁴ + 6 s⁵),  θ = Ω D (2.5 s⁴ − 3 s⁵ + s⁶)

The rig's rotation centre is fixed in space, so a sensor at lever arm ``r`` (body frame,
m, from the rotation axis) feels, besides gravity, ``a_b = α_b × r + ω_b × (ω_b × r)``
(tangential + centripetal, ``|ω² r|`` for ``r ⊥ ω``). Specific force and field::

    f_b = R(q)ᵀ (0, 0, g) + a_b        (+g up at rest)
    m_b = R(q)ᵀ h_e                      (h_e from :func:`geomagnetic_field`, ENU)

Everything here is NumPy float64 (the truth is built once, then corrupted in JAX).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from acs_jax.sim.ideal import IdealMotion

__all__ = ["geomagnetic_field", "Trajectory", "GRAVITY", "SEOUL_FIELD", "np_quat_mul", "np_quat_exp",
           "np_quat_rotate_inv", "np_quat_from_rpy", "np_quat_log"]

GRAVITY = 9.80665  # m/s², standard gravity
# Seoul, 2008 epoch (IGRF): total intensity ≈ 50 µT, inclination ≈ 53°, declination ≈ −8°.
SEOUL_FIELD = (50.0, 53.0, -8.0)


def geomagnetic_field(intensity_uT: float = 50.0, inclination_deg: float = 53.0,
                      declination_deg: float = -8.0) -> np.ndarray:
    """Local geomagnetic field in ENU (µT).

    With intensity ``F``, inclination (dip, positive downward) ``I`` and declination
    (east of true north positive) ``D``: ``H = F cos I``,
    ``h_e = (H sin D, H cos D, −F sin I)``.
    """
    F, inc, dec = float(intensity_uT), np.deg2rad(inclination_deg), np.deg2rad(declination_deg)
    H = F * np.cos(inc)
    return np.array([H * np.sin(dec), H * np.cos(dec), -F * np.sin(inc)])


# ------------------------------------------------------------------ NumPy quaternion helpers
def np_quat_mul(p, q):
    pw, px, py, pz = np.moveaxis(np.asarray(p), -1, 0)
    qw, qx, qy, qz = np.moveaxis(np.asarray(q), -1, 0)
    return np.stack([pw * qw - px * qx - py * qy - pz * qz, pw * qx + px * qw + py * qz - pz * qy,
                     pw * qy - px * qz + py * qw + pz * qx, pw * qz + px * qy - py * qx + pz * qw], -1)


def np_quat_exp(r):
    r = np.asarray(r, float)
    a = np.linalg.norm(r, axis=-1, keepdims=True)
    safe = np.where(a > 1e-12, a, 1.0)
    s = np.where(a > 1e-12, np.sin(0.5 * a) / safe, 0.5)
    return np.concatenate([np.cos(0.5 * a), s * r], -1)


def np_quat_log(q):
    q = np.asarray(q, float)
    q = q * np.where(q[..., :1] < 0, -1.0, 1.0)
    s = np.linalg.norm(q[..., 1:], axis=-1, keepdims=True)
    ang = 2.0 * np.arctan2(s, q[..., :1])
    return np.where(s > 1e-12, ang / np.where(s > 1e-12, s, 1.0), 2.0) * q[..., 1:]


def np_quat_rotate_inv(q, v):
    """``R(q)ᵀ v`` (earth → body)."""
    q = np.asarray(q, float)
    qc = q * np.array([1.0, -1.0, -1.0, -1.0])
    u = qc[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + qc[..., :1] * t + np.cross(u, t)


def np_quat_from_rpy(roll, pitch, yaw):
    """Quaternion of ``Rz(yaw) Ry(pitch) Rx(roll)`` (rad)."""
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    return np.stack([cy * cp * cr + sy * sp * sr, cy * cp * sr - sy * sp * cr,
                     cy * sp * cr + sy * cp * sr, sy * cp * cr - cy * sp * sr], -1)


def _mj(s):
    """Minimum-jerk shape ``10s³ − 15s⁴ + 6s⁵`` and its first two derivatives in ``s``."""
    return (10 * s**3 - 15 * s**4 + 6 * s**5, 30 * s**2 - 60 * s**3 + 30 * s**4, 60 * s - 180 * s**2 + 120 * s**3)


@dataclass
class _Seg:
    u: np.ndarray  # body axis (unit)
    theta: np.ndarray  # (n,) angle from the segment start
    rate: np.ndarray  # (n,) θ̇
    accel: np.ndarray  # (n,) θ̈


@dataclass
class Trajectory:
    """Builder: ``Trajectory(rate_hz).hold(…).move(…).spin(…).build(...) -> IdealMotion``.

    Each call appends samples at ``rate_hz``; ``name`` labels a *section* (a sample
    range ``[start, stop)`` with an ``info`` dict, exported in ``extras["sections"]``).
    """

    rate_hz: float = 500.0
    q0: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))
    _q: list = field(default_factory=list)
    _w: list = field(default_factory=list)
    _al: list = field(default_factory=list)
    _r: list = field(default_factory=list)
    sections: list = field(default_factory=list)
    infos: list = field(default_factory=list)

    def __post_init__(self):
        self.q0 = np.asarray(self.q0, float) / np.linalg.norm(self.q0)
        self._cur = self.q0.copy()

    # ------------------------------------------------------------------ state
    @property
    def n(self) -> int:
        return int(sum(len(a) for a in self._q))

    @property
    def current(self) -> np.ndarray:
        """Orientation (body→ENU) at the end of what has been built."""
        return self._cur.copy()

    def _samples(self, seconds: float) -> int:
        return max(int(round(seconds * self.rate_hz)), 1)

    def _append(self, seg: _Seg, name: str | None, info: dict | None, lever_arm=None):
        start = self.n
        self._r.append(np.broadcast_to(np.zeros(3) if lever_arm is None else np.asarray(lever_arm, float),
                                       (len(seg.theta), 3)))
        q = np_quat_mul(np.broadcast_to(self._cur, (len(seg.theta), 4)), np_quat_exp(seg.u[None] * seg.theta[:, None]))
        self._q.append(q)
        self._w.append(seg.u[None] * seg.rate[:, None])
        self._al.append(seg.u[None] * seg.accel[:, None])
        self._cur = q[-1] / np.linalg.norm(q[-1])
        if name is not None:
            self.sections.append((name, start, self.n))
            self.infos.append(dict(info or {}))
        return self

    # ------------------------------------------------------------------ segments
    def hold(self, seconds: float, name: str | None = None, info: dict | None = None) -> "Trajectory":
        """Stay still for ``seconds``; a section of ``kind="static"`` if named."""
        n = self._samples(seconds)
        z = np.zeros(n)
        info = {"kind": "static", **(info or {})}
        return self._append(_Seg(np.array([0.0, 0.0, 1.0]), z, z, z), name, info)

    def move(self, axis_body, angle_rad: float, seconds: float, name: str | None = None,
             info: dict | None = None, lever_arm=None) -> "Trajectory":
        """Minimum-jerk rotation by ``angle_rad`` about the body axis ``axis_body``.

        ``lever_arm``: the sensor's position from the centre of rotation in the body frame
        (m) during the move (a hand turning the sensor at the end of a forearm); it adds
        ``α × r + ω × (ω × r)`` to the specific force. Elsewhere the lever arm is zero."""
        u = np.asarray(axis_body, float)
        u = u / np.linalg.norm(u)
        n = self._samples(seconds)
        D = n / self.rate_hz
        s = np.arange(1, n + 1) / n
        f, f1, f2 = _mj(s)
        info = {"kind": "move", **(info or {})}
        return self._append(_Seg(u, angle_rad * f, angle_rad * f1 / D, angle_rad * f2 / D**2), name, info, lever_arm)

    def move_earth(self, axis_earth, angle_rad: float, seconds: float, name: str | None = None,
                   info: dict | None = None) -> "Trajectory":
        """Minimum-jerk rotation about an axis fixed in ENU."""
        u = np_quat_rotate_inv(self._cur, np.asarray(axis_earth, float))
        return self.move(u, angle_rad, seconds, name, info)

    def move_to(self, q_target, seconds: float, name: str | None = None, info: dict | None = None,
                lever_arm=None) -> "Trajectory":
        """Minimum-jerk rotation (shortest, about one body axis) to ``q_target`` (``lever_arm``
        as in :meth:`move`)."""
        qc = self._cur * np.array([1.0, -1.0, -1.0, -1.0])
        r = np_quat_log(np_quat_mul(qc, np.asarray(q_target, float)))
        ang = float(np.linalg.norm(r))
        if ang < 1e-12:
            return self.hold(seconds, name, info)
        return self.move(r / ang, ang, seconds, name, info, lever_arm)

    def spin(self, axis_earth, rate_rad_s: float, seconds: float, ramp_s: float = 1.0, name: str | None = None,
             info: dict | None = None, lever_arm=None) -> "Trajectory":
        """Rate-table spin about an ENU axis: minimum-jerk ramp up to ``rate_rad_s``,
        ``seconds`` at constant rate (the named section, ``kind="rate"``), ramp down.

        ``lever_arm``: the sensor's position from the table axis in the body frame (m)
        during the spin (ramps included); elsewhere the lever arm is zero."""
        u = np_quat_rotate_inv(self._cur, np.asarray(axis_earth, float))
        u = u / np.linalg.norm(u)
        W = float(rate_rad_s)
        if ramp_s > 0:
            n = self._samples(ramp_s)
            D = n / self.rate_hz
            s = np.arange(1, n + 1) / n
            f, f1, _ = _mj(s)
            th = W * D * (2.5 * s**4 - 3 * s**5 + s**6)
            self._append(_Seg(u, th, W * f, W * f1 / D), None, None, lever_arm)
        n = self._samples(seconds)
        k = np.arange(1, n + 1) / self.rate_hz
        rate_b = (u * W).tolist()
        self._append(_Seg(u, W * k, np.full(n, W), np.zeros(n)), name,
                     {"kind": "rate", "rate_body": rate_b,
                      "lever_arm_m": [0.0, 0.0, 0.0] if lever_arm is None else list(map(float, lever_arm)),
                      **(info or {})}, lever_arm)
        if ramp_s > 0:
            n = self._samples(ramp_s)
            D = n / self.rate_hz
            s = np.arange(1, n + 1) / n
            f, f1, _ = _mj(s)
            g = 1.0 - f
            # θ = W D (s − (2.5 s⁴ − 3 s⁵ + s⁶)), θ̇ = W (1 − f), θ̈ = −W f'/D
            th = W * D * (s - (2.5 * s**4 - 3 * s**5 + s**6))
            self._append(_Seg(u, th, W * g, -W * f1 / D), None, None, lever_arm)
        return self

    # ------------------------------------------------------------------ output
    def build(self, name: str, field_enu=None, temp=25.0, gravity: float = GRAVITY,
              extras: dict | None = None) -> IdealMotion:
        """The :class:`IdealMotion` of everything appended.

        ``temp``: °C, a number or a function of time ``t`` (s) returning an array;
        ``field_enu``: µT (default: Seoul, :data:`SEOUL_FIELD`).
        """
        q = np.concatenate(self._q)
        w = np.concatenate(self._w)
        al = np.concatenate(self._al)
        n = q.shape[0]
        t = np.arange(n) / self.rate_hz
        h = geomagnetic_field(*SEOUL_FIELD) if field_enu is None else np.asarray(field_enu, float)
        r = np.concatenate(self._r)
        a_b = np.cross(al, r) + np.cross(w, np.cross(w, r))
        acc = np_quat_rotate_inv(q, np.array([0.0, 0.0, gravity])) + a_b
        mag = np_quat_rotate_inv(q, h)
        T = np.asarray(temp(t) if callable(temp) else np.full(n, float(temp)), float)
        ex = {
            "sections": [[s, int(a), int(b)] for s, a, b in self.sections],
            "section_info": self.infos,
            "field_enu_uT": h.tolist(),
            "gravity": float(gravity),
            "sim_rate_hz": float(self.rate_hz),
        }
        ex.update(extras or {})
        return IdealMotion(t=t, quat=q, gyr=w, acc=acc, mag=mag, temp=T, name=name, extras=ex)
