"""A multicopter control cascade in PX4's layout, in plain floats for speed.

position -> velocity -> acceleration -> attitude and thrust -> body rates -> torques
-> rotor mixing with saturation. World frame ENU, body frame FLU. It knows nothing of
PyBullet: it maps a measured state and a setpoint to the four rotor thrusts (N); the
simulator turns those into rotor speed commands (``w = sqrt(f / k_f)``).
"""

from __future__ import annotations

import math
from math import isnan

from .airframe import Airframe
from .state import AttitudeTarget, Setpoint

G = 9.81
ROTOR_COUNT = 4
"""Rotors of the airframe (the mixer is 4x4): the collective thrust is at most this
many times one rotor's."""
VELOCITY_DERIVATIVE_FILTER = 0.2
"""Gain of the first-order low-pass filter on the differentiated velocity (the velocity
loop's D term), per outer step."""
MIN_THRUST_FRACTION_OF_WEIGHT = 0.1
"""The vertical force the velocity loop asks for is at least this fraction of the weight
(the vehicle never commands a free fall)."""
THRUST_HEADROOM = 0.9
"""The vertical force is at most this fraction of the collective maximum, leaving the
rest for attitude control."""


def _clamp(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else hi if v > hi else v


class MulticopterController:
    """Cascaded PID controller with tilt limit, anti-windup and a desaturating mixer."""

    def __init__(
        self, airframe: Airframe, max_horizontal_speed: float, outer_ratio: int = 1
    ) -> None:
        """``outer_ratio``: inner-loop steps per outer (position/velocity) step."""
        af = airframe
        self.outer_ratio = outer_ratio
        self.af = af
        self.max_speed = max_horizontal_speed
        self.mass = af.mass_kg
        self.ixx, self.iyy, self.izz = af.inertia_kgm2
        self.tan_tilt = math.tan(af.max_tilt_rad)
        self.f_max = af.max_rotor_thrust_n
        self.kf = af.thrust_coefficient
        self.w_min = af.min_rotor_speed
        self.w_max = af.max_rotor_speed
        self.drag_q = af.drag_quadratic
        self.drag_l = af.drag_linear
        self.r_max = min(af.max_body_rates[2], af.max_yaw_rate)
        # Mixer: [T, tau_x, tau_y, tau_z] = A f, with f the four rotor thrusts.
        rows = [
            [1.0, 1.0, 1.0, 1.0],
            [py for _, py in af.rotor_positions_m],
            [-px for px, _ in af.rotor_positions_m],
            [-s * af.moment_coefficient for s in af.rotor_spin],
        ]
        inv = _inverse4(rows)
        self._mix_k = tuple(inv[i][j] for i in range(4) for j in range(4))
        # the inner loops' gains and limits as plain floats, unpacked once per step
        mr = af.max_body_rates
        self._attitude_k = (*af.attitude_p, mr[0], mr[1], self.r_max, ROTOR_COUNT * self.f_max)
        self._rate_k = (
            *af.rate_p,
            *af.rate_i,
            *af.rate_d,
            *af.rate_i_limit,
            self.ixx,
            self.iyy,
            self.izz,
        )
        self.reset(0.0)

    def reset(self, yaw: float) -> None:
        """Clear integrators and filters; hold the given heading."""
        self.vel_int = [0.0, 0.0, 0.0]
        self.rate_int = [0.0, 0.0, 0.0]
        self.prev_vel: tuple[float, float, float] | None = None
        self.prev_rates: tuple[float, float, float] | None = None
        self.accel_f = [0.0, 0.0, 0.0]
        self.yaw_hold = yaw
        self.thrust_sp = 0.0
        self.rate_sp = (0.0, 0.0, 0.0)
        self.accel_sp = (0.0, 0.0, 0.0)
        self.force_sp = (0.0, 0.0, self.mass * G)
        c, s = math.cos(yaw), math.sin(yaw)
        self.att_sp = (c, s, 0.0, -s, c, 0.0, 0.0, 0.0, 1.0)

    def update(
        self,
        sp: Setpoint,
        pos: tuple[float, float, float],
        vel: tuple[float, float, float],
        rot: tuple[float, ...],
        rates: tuple[float, float, float],
        dt: float,
        outer: bool = True,
    ) -> tuple[float, float, float, float]:
        """One cascade pass; returns the four rotor thrust commands in newtons.

        ``rot`` is the body-to-world rotation matrix, row-major (9 floats), as
        PyBullet's getMatrixFromQuaternion gives it. With ``outer=False`` only the
        attitude and rate loops run, on the last position/velocity output: the
        outer loops may run slower than the inner ones, as in PX4.
        """
        if outer:
            self.update_outer(sp, pos, vel, dt * self.outer_ratio)
        return self.update_inner(sp, rot, rates, dt)

    def update_outer(
        self,
        sp: Setpoint,
        pos: tuple[float, float, float],
        vel: tuple[float, float, float],
        dt: float,
    ) -> None:
        """Position and velocity loops: store the desired force and attitude."""
        af = self.af
        # --- position -> velocity setpoint
        kp = af.position_p
        vx_sp = 0.0 if isnan(sp.vx) else sp.vx
        vy_sp = 0.0 if isnan(sp.vy) else sp.vy
        vz_sp = 0.0 if isnan(sp.vz) else sp.vz
        if not isnan(sp.x):
            vx_sp += kp[0] * (sp.x - pos[0])
        if not isnan(sp.y):
            vy_sp += kp[1] * (sp.y - pos[1])
        if not isnan(sp.z):
            vz_sp += kp[2] * (sp.z - pos[2])
        vh = math.hypot(vx_sp, vy_sp)
        if vh > self.max_speed:
            s = self.max_speed / vh
            vx_sp *= s
            vy_sp *= s
            vh = self.max_speed
        vz_sp = _clamp(vz_sp, -af.max_descent_mps, af.max_climb_mps)

        # --- velocity PID -> acceleration setpoint (derivative on measurement)
        if self.prev_vel is None:
            self.prev_vel = vel
        a = VELOCITY_DERIVATIVE_FILTER
        acc = self.accel_f
        pv = self.prev_vel
        acc[0] += a * ((vel[0] - pv[0]) / dt - acc[0])
        acc[1] += a * ((vel[1] - pv[1]) / dt - acc[1])
        acc[2] += a * ((vel[2] - pv[2]) / dt - acc[2])
        self.prev_vel = vel
        kvp, kvi, kvd, ilim = af.velocity_p, af.velocity_i, af.velocity_d, af.velocity_i_limit
        ex, ey, ez = vx_sp - vel[0], vy_sp - vel[1], vz_sp - vel[2]
        vi = self.vel_int
        # drag feed-forward of the commanded velocity (the airframe's own drag model)
        ffx = (self.drag_q * vh + self.drag_l) * vx_sp / self.mass
        ffy = (self.drag_q * vh + self.drag_l) * vy_sp / self.mass
        ax = kvp[0] * ex + vi[0] - kvd[0] * acc[0] + ffx
        ay = kvp[1] * ey + vi[1] - kvd[1] * acc[1] + ffy
        az = kvp[2] * ez + vi[2] - kvd[2] * acc[2]
        if not isnan(sp.ax) or not isnan(sp.ay) or not isnan(sp.az):
            ax, ay, az = _with_acceleration(sp, ax, ay, az)
        amax = af.max_horizontal_accel
        ah = math.hypot(ax, ay)
        sat_h = ah > amax
        if sat_h:
            s = amax / ah
            ax *= s
            ay *= s

        # --- acceleration -> thrust vector with vertical priority and tilt limit
        fz = self.mass * (az + G)
        fz_min = MIN_THRUST_FRACTION_OF_WEIGHT * self.mass * G
        fz_max = ROTOR_COUNT * self.f_max * THRUST_HEADROOM
        sat_z = fz < fz_min or fz > fz_max
        fz = _clamp(fz, fz_min, fz_max)
        fx, fy = self.mass * ax, self.mass * ay
        fh = math.hypot(fx, fy)
        fh_max = fz * self.tan_tilt
        if fh > fh_max:
            s = fh_max / fh
            fx *= s
            fy *= s
            sat_h = True
        # anti-windup: integrate only while the loop is not saturated
        if not sat_h:
            v0 = vi[0] + kvi[0] * ex * dt
            v1 = vi[1] + kvi[1] * ey * dt
            vi[0] = -ilim[0] if v0 < -ilim[0] else ilim[0] if v0 > ilim[0] else v0
            vi[1] = -ilim[1] if v1 < -ilim[1] else ilim[1] if v1 > ilim[1] else v1
        if not sat_z:
            v2 = vi[2] + kvi[2] * ez * dt
            vi[2] = -ilim[2] if v2 < -ilim[2] else ilim[2] if v2 > ilim[2] else v2
        self.accel_sp = (ax, ay, az)

        # --- thrust vector + heading -> desired attitude (columns xd, yd, zd)
        fn = math.sqrt(fx * fx + fy * fy + fz * fz)
        zx, zy, zz = fx / fn, fy / fn, fz / fn
        if not isnan(sp.yaw):
            yaw_sp = sp.yaw
            self.yaw_hold = yaw_sp
        else:
            if not isnan(sp.yaw_rate):
                rate = _clamp(sp.yaw_rate, -af.max_yaw_rate, af.max_yaw_rate)
                self.yaw_hold += rate * dt
            yaw_sp = self.yaw_hold
        cx, cy = math.cos(yaw_sp), math.sin(yaw_sp)
        # yd = zd x c (c = heading in the horizontal plane), normalised
        yx, yy, yz = -zz * cy, zz * cx, zx * cy - zy * cx
        yn = math.sqrt(yx * yx + yy * yy + yz * yz)
        yx, yy, yz = yx / yn, yy / yn, yz / yn
        xx, xy, xz = yy * zz - yz * zy, yz * zx - yx * zz, yx * zy - yy * zx

        self.force_sp = (fx, fy, fz)
        self.att_sp = (xx, xy, xz, yx, yy, yz, zx, zy, zz)

    def update_inner(
        self,
        sp: Setpoint,
        rot: tuple[float, ...],
        rates: tuple[float, float, float],
        dt: float,
    ) -> tuple[float, float, float, float]:
        """Attitude and rate loops and the mixer, at the physics rate."""
        fx, fy, fz = self.force_sp
        xx, xy, xz, yx, yy, yz, zx, zy, zz = self.att_sp
        kap0, kap1, kap2, mr0, mr1, rmax, f_all = self._attitude_k
        # collective thrust: project the desired force on the current body z axis
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = rot
        thrust = fx * r02 + fy * r12 + fz * r22
        thrust = 0.0 if thrust < 0.0 else f_all if thrust > f_all else thrust
        self.thrust_sp = thrust

        # --- attitude error on SO(3): e = 1/2 vee(Rd^T R - R^T Rd), body frame
        # M = Rd^T R entries needed (Rd columns x, y, z)
        m01 = xx * r01 + xy * r11 + xz * r21
        m02 = xx * r02 + xy * r12 + xz * r22
        m10 = yx * r00 + yy * r10 + yz * r20
        m12 = yx * r02 + yy * r12 + yz * r22
        m20 = zx * r00 + zy * r10 + zz * r20
        m21 = zx * r01 + zy * r11 + zz * r21
        ex_r = 0.5 * (m21 - m12)
        ey_r = 0.5 * (m02 - m20)
        ez_r = 0.5 * (m10 - m01)
        p_sp = -kap0 * ex_r
        q_sp = -kap1 * ey_r
        p_sp = -mr0 if p_sp < -mr0 else mr0 if p_sp > mr0 else p_sp
        q_sp = -mr1 if q_sp < -mr1 else mr1 if q_sp > mr1 else q_sp
        r_sp = -kap2 * ez_r
        yaw_rate = sp.yaw_rate
        if not isnan(yaw_rate) and isnan(sp.yaw):
            r_sp += yaw_rate
        r_sp = -rmax if r_sp < -rmax else rmax if r_sp > rmax else r_sp
        return self.update_rates(thrust, p_sp, q_sp, r_sp, rates, dt)

    def update_attitude(
        self,
        target: AttitudeTarget,
        rot: tuple[float, ...],
        rates: tuple[float, float, float],
        dt: float,
    ) -> tuple[float, float, float, float]:
        """An attitude or body-rate target: the attitude and rate loops, no outer loops."""
        thrust = _clamp(target.thrust, 0.0, 1.0) * ROTOR_COUNT * self.f_max
        p_sp, q_sp, r_sp = (0.0 if isnan(v) else v for v in target.rates)
        R = target.rotation
        if R is None:
            mr = self.af.max_body_rates
            self.thrust_sp = thrust
            return self.update_rates(
                thrust,
                _clamp(p_sp, -mr[0], mr[0]),
                _clamp(q_sp, -mr[1], mr[1]),
                _clamp(r_sp, -self.r_max, self.r_max),
                rates,
                dt,
            )
        zx, zy, zz = R[2], R[5], R[8]
        self.att_sp = (R[0], R[3], R[6], R[1], R[4], R[7], zx, zy, zz)
        self.force_sp = (thrust * zx, thrust * zy, thrust * zz)
        self.yaw_hold = math.atan2(R[3], R[0])
        return self.update_inner(Setpoint(yaw_rate=r_sp), rot, rates, dt)

    def update_rates(
        self,
        thrust: float,
        p_sp: float,
        q_sp: float,
        r_sp: float,
        rates: tuple[float, float, float],
        dt: float,
    ) -> tuple[float, float, float, float]:
        """Rate loop and mixer: collective thrust (N) and FLU body-rate setpoints -> rotors.

        The mixer desaturates like PX4's (airmode off): roll and pitch come first, and
        if they do not fit they are scaled down; then the collective is shifted to
        bring every rotor inside [0, f_max]; yaw gets what headroom is left. Unrolled,
        with the gains held as plain floats: this runs at the physics rate.
        """
        self.rate_sp = (p_sp, q_sp, r_sp)
        p, q, r = rates
        prev = self.prev_rates
        pp, pq, pr = rates if prev is None else prev
        self.prev_rates = rates
        (krp0, krp1, krp2, kri0, kri1, kri2, krd0, krd1, krd2,
         rl0, rl1, rl2, ixx, iyy, izz) = self._rate_k  # fmt: skip
        ri = self.rate_int
        ri0, ri1, ri2 = ri
        e0, e1, e2 = p_sp - p, q_sp - q, r_sp - r
        al0 = krp0 * e0 + ri0 - krd0 * (p - pp) / dt
        al1 = krp1 * e1 + ri1 - krd1 * (q - pq) / dt
        al2 = krp2 * e2 + ri2 - krd2 * (r - pr) / dt
        tx = ixx * al0 + (izz - iyy) * q * r
        ty = iyy * al1 + (ixx - izz) * p * r
        tz = izz * al2 + (iyy - ixx) * p * q

        # --- mixer: [T, tau_x, tau_y, tau_z] -> four rotor thrusts
        (a00, a01, a02, a03, a10, a11, a12, a13,
         a20, a21, a22, a23, a30, a31, a32, a33) = self._mix_k  # fmt: skip
        fmax = self.f_max
        b0, b1, b2, b3 = a00 * thrust, a10 * thrust, a20 * thrust, a30 * thrust
        r0 = a01 * tx + a02 * ty
        r1 = a11 * tx + a12 * ty
        r2 = a21 * tx + a22 * ty
        r3 = a31 * tx + a32 * ty
        f0, f1, f2, f3 = b0 + r0, b1 + r1, b2 + r2, b3 + r3
        lo = f0 if f0 < f1 else f1
        lo = lo if lo < f2 else f2
        lo = lo if lo < f3 else f3
        hi = f0 if f0 > f1 else f1
        hi = hi if hi > f2 else f2
        hi = hi if hi > f3 else f3
        clipped = False
        if lo < 0.0 or hi > fmax:
            clipped = True
            spread = max(r0, r1, r2, r3) - min(r0, r1, r2, r3)
            if spread > fmax:
                s = fmax / spread
                f0, f1, f2, f3 = b0 + r0 * s, b1 + r1 * s, b2 + r2 * s, b3 + r3 * s
                lo = min(f0, f1, f2, f3)
                hi = max(f0, f1, f2, f3)
            if lo < 0.0:
                f0, f1, f2, f3 = f0 - lo, f1 - lo, f2 - lo, f3 - lo
            elif hi > fmax:
                d = hi - fmax
                f0, f1, f2, f3 = f0 - d, f1 - d, f2 - d, f3 - d
        y0, y1, y2, y3 = a03 * tz, a13 * tz, a23 * tz, a33 * tz
        scale = _yaw_share(_yaw_share(1.0, f0, y0, fmax), f1, y1, fmax)
        scale = _yaw_share(_yaw_share(scale, f2, y2, fmax), f3, y3, fmax)
        if scale < 1.0:
            clipped = True
            scale = max(scale, 0.0)
        f0, f1, f2, f3 = f0 + scale * y0, f1 + scale * y1, f2 + scale * y2, f3 + scale * y3

        if not clipped:
            i0 = ri0 + kri0 * e0 * dt
            i1 = ri1 + kri1 * e1 * dt
            i2 = ri2 + kri2 * e2 * dt
            ri[0] = -rl0 if i0 < -rl0 else rl0 if i0 > rl0 else i0
            ri[1] = -rl1 if i1 < -rl1 else rl1 if i1 > rl1 else i1
            ri[2] = -rl2 if i2 < -rl2 else rl2 if i2 > rl2 else i2
        return (
            (f0 if f0 > 0.0 else 0.0) if f0 < fmax else fmax,
            (f1 if f1 > 0.0 else 0.0) if f1 < fmax else fmax,
            (f2 if f2 > 0.0 else 0.0) if f2 < fmax else fmax,
            (f3 if f3 > 0.0 else 0.0) if f3 < fmax else fmax,
        )


def _yaw_share(scale: float, f: float, y: float, fmax: float) -> float:
    """``scale``, lowered if that share of yaw thrust ``y`` would take rotor thrust ``f``
    outside [0, fmax]."""
    if y > 0.0:
        if f + y > fmax:
            return min(scale, (fmax - f) / y)
    elif y < 0.0 and f + y < 0.0:
        return min(scale, -f / y)
    return scale


def _with_acceleration(sp: Setpoint, ax: float, ay: float, az: float) -> tuple[float, ...]:
    """Add the setpoint's acceleration: a feed-forward, or the whole command on an axis
    with neither position nor velocity."""
    out = []
    for a_pid, a_sp, pos, vel in (
        (ax, sp.ax, sp.x, sp.vx),
        (ay, sp.ay, sp.y, sp.vy),
        (az, sp.az, sp.z, sp.vz),
    ):
        if isnan(a_sp):
            out.append(a_pid)
        elif isnan(pos) and isnan(vel):
            out.append(a_sp)
        else:
            out.append(a_pid + a_sp)
    return tuple(out)


def _inverse4(a: list[list[float]]) -> list[list[float]]:
    """Gauss-Jordan inverse of a 4x4 matrix (done once, at construction)."""
    n = 4
    m = [row[:] + [1.0 if i == j else 0.0 for j in range(n)] for i, row in enumerate(a)]
    for col in range(n):
        pivot = max(range(col, n), key=lambda r: abs(m[r][col]))
        if abs(m[pivot][col]) < 1e-12:
            raise ValueError("rotor layout gives a singular mixer")
        m[col], m[pivot] = m[pivot], m[col]
        pv = m[col][col]
        m[col] = [v / pv for v in m[col]]
        for r in range(n):
            if r != col:
                k = m[r][col]
                m[r] = [vr - k * vc for vr, vc in zip(m[r], m[col], strict=True)]
    return [row[n:] for row in m]
