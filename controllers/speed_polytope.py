"""The speed limit |v_i| <= v_m,i of the CBF-QPs: the plane K-gon (METHODS.md 4.3) and the
3-D polytope inside the ball (METHODS.md 4.7).

The plane QPs bound v_i by the regular K-gon inscribed in the speed disc with a vertex on
v_hat_i (:func:`speed_rows`). In R^3 the ball is replaced by the
latitude/longitude polytope with its pole on v_hat_i: K meridians (longitudes
phi_j = 2 pi j / K) and K / 2 latitude bands (polar angles theta_l = 2 pi l / K,
l = 0 .. K / 2), K even. Its vertices are the two poles and the K (K / 2 - 1) points
(sin theta_l cos phi_j, sin theta_l sin phi_j, cos theta_l) of the unit sphere; every
meridian plane through a vertex cuts it in the plane K-gon with a vertex on the pole.
Its faces are the K triangles at each pole and the K (K / 2 - 2) trapezoids between two
rings (planar: their two ring edges are parallel), F = K^2 / 2 faces. A face's normal lies
in its mid-longitude plane psi_j = phi_j + pi / K; there its trace is the line through
(cos(pi/K) sin theta, cos theta) for its two polar angles, so its distance from the centre is

    c = cos^2(pi/K) / sqrt(cos^2(pi/K) cos^2 theta_m + sin^2 theta_m),

theta_m the band's middle polar angle. The rows n_f^T v_i <= v_m,i c_f keep v_i inside the
ball (the polytope is the convex hull of points on the sphere) and admit every velocity of
length v_m,i min_f c_f: the inscribed-ball ratio, the speed the rows give up in the worst
direction (K = 8: 32 faces, 0.8629; 12: 72, 0.9351; 16: 128, 0.9626). The pole, v_hat_i
itself at |v_hat_i| = v_m,i, is a vertex: free flight reaches full speed, as in the plane.

Orientation: the base polytope's pole (+z) is turned onto the unit heading t, its x axis
onto ``controllers.apf3d.normal_of(t)`` (a function of t alone, so every call and every
robot turns it alike) and its y axis onto t x that normal.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from controllers.apf3d import normal_of


# -- the plane: the K-gon of METHODS.md 4.3 ------------------------------------------------
def speed_base(sides: int) -> FloatArray:
    """Unit normals (K, 2) of the K-gon with a vertex at heading 0: angles pi/K + 2 pi k/K."""
    a = math.pi / sides + 2.0 * math.pi * np.arange(sides) / sides
    return np.stack([np.cos(a), np.sin(a)], axis=-1)


def speed_rows(
    t: Any, v_max: FloatArray | float, base: FloatArray, out: FloatArray | None = None
) -> tuple[FloatArray, FloatArray]:
    """Speed polygon rows n_k^T v_i <= v_m,i cos(pi/K), rotated to the unit heading ``t``.

    t: unit heading of v_hat_i, (M, 2), or a (tx, ty) pair (one robot); base:
    ``speed_base(K)``; out: where to write the normals. Returns normals (M, K, 2) or
    (K, 2) and the bound v_m cos(pi/K) [m/s], (M,) or ().
    """
    if isinstance(t, tuple):
        rot = np.array(((t[0], t[1]), (-t[1], t[0])))
    else:
        rot = np.empty((*t.shape[:-1], 2, 2))
        rot[..., 0, :] = t
        rot[..., 1, 0] = -t[..., 1]
        rot[..., 1, 1] = t[..., 0]
    # rows [c, s] and [-s, c]: base @ rot rotates each normal by theta
    return np.matmul(base, rot, out=out), np.asarray(v_max) * math.cos(math.pi / len(base))


FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Polytope:
    """The base polytope (pole +z) of ``speed_sides`` K: its rows n^T v <= c (unit-speed
    ball) and its vertices.

    normals: (F, 3) unit outward normals; bounds: (F,) their distances c_f from the centre;
    vertices: (V, 3) on the unit sphere, the north pole first; faces: vertex indices of each
    face (3 or 4), row by row with ``normals``.
    """

    sides: int
    normals: FloatArray
    bounds: FloatArray
    vertices: FloatArray
    faces: tuple[tuple[int, ...], ...]

    @property
    def inscribed_ratio(self) -> float:
        """The largest ball inside the polytope, as a share of the unit ball: min_f c_f."""
        return float(self.bounds.min())


def band_bound(sides: int, theta_m: float) -> float:
    """c of a face of the band with middle polar angle theta_m (module docstring)."""
    k2 = math.cos(math.pi / sides) ** 2
    return k2 / math.sqrt(k2 * math.cos(theta_m) ** 2 + math.sin(theta_m) ** 2)


def inscribed_ratio(sides: int) -> float:
    """min_f c_f in closed form: the band whose middle polar angle is nearest pi/2."""
    bands = sides // 2
    theta_m = [math.pi * (l + 0.5) / bands for l in range(bands)]
    return min(band_bound(sides, th) for th in theta_m)


@functools.cache
def polytope(sides: int) -> Polytope:
    """The base polytope of K = ``sides`` meridians (even, >= 4): module docstring."""
    if sides < 4 or sides % 2:
        raise ValueError(f"the 3-D speed polytope needs an even speed_sides >= 4, got {sides}")
    bands = sides // 2
    phi = 2.0 * math.pi * np.arange(sides) / sides
    theta = math.pi * np.arange(bands + 1) / bands
    rings = [
        np.column_stack(
            (np.sin(th) * np.cos(phi), np.sin(th) * np.sin(phi), np.full(sides, np.cos(th)))
        )
        for th in theta[1:-1]
    ]
    vertices = np.vstack([[[0.0, 0.0, 1.0]], *rings, [[0.0, 0.0, -1.0]]])
    south = len(vertices) - 1

    def ring(l: int, j: int) -> int:  # vertex index of ring l (1 .. bands - 1), longitude j
        return 1 + (l - 1) * sides + j % sides

    c = math.cos(math.pi / sides)
    normals: list[tuple[float, float, float]] = []
    bounds: list[float] = []
    faces: list[tuple[int, ...]] = []
    for l in range(bands):
        t0, t1 = theta[l], theta[l + 1]
        r0, z0 = c * math.sin(t0), math.cos(t0)  # the face's trace in its mid-longitude plane
        r1, z1 = c * math.sin(t1), math.cos(t1)
        nr, nz = z0 - z1, r1 - r0  # outward: perpendicular to (r1 - r0, z1 - z0)
        norm = math.hypot(nr, nz)
        nr, nz = nr / norm, nz / norm
        bound = nr * r0 + nz * z0
        for j in range(sides):
            psi = phi[j] + math.pi / sides
            normals.append((nr * math.cos(psi), nr * math.sin(psi), nz))
            bounds.append(bound)
            if l == 0:
                faces.append((0, ring(1, j), ring(1, j + 1)))
            elif l == bands - 1:
                faces.append((ring(l, j), ring(l, j + 1), south))
            else:
                faces.append((ring(l, j), ring(l, j + 1), ring(l + 1, j + 1), ring(l + 1, j)))
    return Polytope(sides, np.array(normals), np.array(bounds), vertices, tuple(faces))


def heading_frames(t: FloatArray) -> FloatArray:
    """Rotations (M, 3, 3) with rows a, b, t for unit headings t (M, 3): a = normal_of(t),
    b = t x a; ``base @ frame`` turns base vectors (pole +z) into the world."""
    a = normal_of(t)
    out = np.empty((len(t), 3, 3))
    out[:, 0] = a
    out[:, 1] = np.cross(t, a)
    out[:, 2] = t
    return out


def heading_frame_one(tx: float, ty: float, tz: float) -> FloatArray:
    """``heading_frames`` of one heading, in floats (the per-robot path): the same
    operations in the same order, so the same numbers."""
    ax = min(range(3), key=lambda k: (abs((tx, ty, tz)[k]), k))
    dot = (tx, ty, tz)[ax]  # e^T t for the unit axis e
    rx, ry, rz = -dot * tx, -dot * ty, -dot * tz
    if ax == 0:
        rx = 1.0 - dot * tx
    elif ax == 1:
        ry = 1.0 - dot * ty
    else:
        rz = 1.0 - dot * tz
    n = math.sqrt(rx * rx + ry * ry + rz * rz)
    ax_, ay_, az_ = rx / n, ry / n, rz / n
    return np.array(
        (
            (ax_, ay_, az_),
            (ty * az_ - tz * ay_, tz * ax_ - tx * az_, tx * ay_ - ty * ax_),
            (tx, ty, tz),
        )
    )


def speed_rows3d(
    t: FloatArray | tuple[float, float, float],
    v_max: FloatArray | float,
    poly: Polytope,
    out: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Speed rows n_f^T v_i <= v_m,i c_f of the polytope turned onto the unit headings t.

    t: (M, 3), or a (tx, ty, tz) triple for one robot; v_max (M,) or a float. Returns
    normals (M, F, 3) or (F, 3) (written into ``out`` when given) and bounds v_m c_f,
    (M, F) or (F,) [m/s].
    """
    if isinstance(t, tuple):
        frame = heading_frame_one(*t)
        return np.matmul(poly.normals, frame, out=out), v_max * poly.bounds
    normals = np.matmul(poly.normals[None], heading_frames(t), out=out)
    return normals, np.asarray(v_max, dtype=float)[:, None] * poly.bounds
