"""The rotation-minimizing (parallel-transport) frame of a space curve (METHODS.md 2.10).

A frame (t, n1, n2) along c(s) is rotation minimizing when n1' has no component along
n2 (no twist about the tangent): n1 is parallel transported. Unlike the Frenet frame it
is defined where the curvature vanishes, and it does not flip at an inflection.

It is computed by the double reflection method (Wang, Juettler, Zheng, Liu, ACM TOG 27,
2008): from a frame (t0, r0) at x0 to the point x1 with tangent t1, reflect in the plane
normal to v1 = x1 - x0 (taking t0 to tL, r0 to rL), then in the plane normal to
v2 = t1 - tL (taking tL to t1); r1 is the image of r0. Its global error against the
exact frame is O(h^4) in the step h. Only the direction of v1 matters, so callers pass
(x1 - x0) / (s1 - s0), which stays well defined as s1 -> s0 (it tends to t0): the frame
between two knots is one double reflection from the knot below, continuous at the knots.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def reflect_twice(w: FloatArray, t0: FloatArray, r0: FloatArray, t1: FloatArray) -> FloatArray:
    """r1 of one double reflection step; every argument (3, M): w along the chord x1 - x0,
    t0, r0 the frame at x0 (unit, orthogonal), t1 the unit tangent at x1."""
    f1 = 2.0 / np.sum(w * w, axis=0)
    rl = r0 - (f1 * np.sum(w * r0, axis=0)) * w
    tl = t0 - (f1 * np.sum(w * t0, axis=0)) * w
    v2 = t1 - tl
    c2 = np.sum(v2 * v2, axis=0)
    f2 = np.where(c2 > 0.0, 2.0 / np.where(c2 > 0.0, c2, 1.0), 0.0)
    return rl - (f2 * np.sum(v2 * rl, axis=0)) * v2


def start_normal(t0: FloatArray) -> FloatArray:
    """n1 at the start: the world axis least aligned with t0 (lowest index on ties), made
    orthogonal to t0 and normalized, (3,)."""
    axis = np.zeros(3)
    axis[int(np.argmin(np.abs(t0)))] = 1.0
    r = axis - float(axis @ t0) * t0
    return r / float(np.linalg.norm(r))


def transport(w: FloatArray, t: FloatArray, r0: FloatArray) -> FloatArray:
    """n1 at knots 0..N, (N + 1, 3): r0 at knot 0, then one double reflection per piece;
    w (N, 3) the chord direction of piece k, t (N + 1, 3) the unit tangents at the knots.

    A recurrence, run in plain floats (a few microseconds a knot)."""
    out = np.empty((len(t), 3))
    out[0] = r0
    rx, ry, rz = (float(v) for v in r0)
    wl, tl = w.tolist(), t.tolist()
    for k in range(len(wl)):
        wx, wy, wz = wl[k]
        ax, ay, az = tl[k]
        bx, by, bz = tl[k + 1]
        f1 = 2.0 / (wx * wx + wy * wy + wz * wz)
        g = f1 * (wx * rx + wy * ry + wz * rz)
        rx, ry, rz = rx - g * wx, ry - g * wy, rz - g * wz
        g = f1 * (wx * ax + wy * ay + wz * az)
        vx, vy, vz = bx - (ax - g * wx), by - (ay - g * wy), bz - (az - g * wz)
        c2 = vx * vx + vy * vy + vz * vz
        if c2 > 0.0:
            g = 2.0 * (vx * rx + vy * ry + vz * rz) / c2
            rx, ry, rz = rx - g * vx, ry - g * vy, rz - g * vz
        g = rx * bx + ry * by + rz * bz  # 0 up to rounding: no drift over many knots
        rx, ry, rz = rx - g * bx, ry - g * by, rz - g * bz
        norm = math.sqrt(rx * rx + ry * ry + rz * rz)
        rx, ry, rz = rx / norm, ry / norm, rz / norm
        out[k + 1] = rx, ry, rz
    return out
