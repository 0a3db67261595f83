"""Assumption 1 for a three-dimensional tube, checked when a Tube3D is built (METHODS.md 2.10).

The cross section at s is the disc of radius r_t(s) about c(s) normal to t_c(s). A tube is
rejected with a TubeError naming the arc length s and the point if

1. a section is not a disc centred on the curve (mu != 0: the profile must be symmetric);
2. r_t <= 0 somewhere;
3. sections meet locally: r_t(s) kappa(s) >= 1 - LOCAL_TOL (the normal planes of nearby
   sections meet at distance 1 / kappa from the curve, on the side of the principal
   normal);
4. sections meet globally: two discs of sections more than one sample apart intersect
   (a self-intersecting curve is one case: both discs hold the common point).

Checks 1-3 sample every CHECK_DS and at the profile's knots. Check 4 samples the discs
every CROSS_DS over [0, L] (the end sections included); candidate pairs are those whose
centres are within r_t + r_t' of each other (KD-tree), and each pair is tested exactly:
the two discs meet iff the chords they cut from the line where their planes meet
overlap (coplanar discs: iff their centres are within r_t + r_t'). Touching within a
relative 1e-9 is not counted.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from tube.curve3d import Curve3D
from tube.errors import TubeError
from tube.validate import CHECK_DS, CROSS_DS, LOCAL_TOL, _grid
from tube.width import Width

FloatArray = NDArray[np.float64]

MU_TOL = 1e-12  # |mu| above this is not a centred section [m]
TOUCH = 1e-9  # relative slack of the disc test


def _where(p: FloatArray) -> str:
    return f"(x, y, z) = ({p[0]:.6g}, {p[1]:.6g}, {p[2]:.6g})"


def validate3d(curve: Curve3D, width: Width) -> None:
    """Raise TubeError unless curve and width form a proper tube in 3-D (Assumption 1)."""
    s = _grid(curve, width, CHECK_DS)  # type: ignore[arg-type]
    p, _, _, _, kappa = curve.frame(s)
    mu, r, _, _ = width.section(s)
    bad = np.flatnonzero(np.abs(mu) > MU_TOL * max(1.0, float(np.abs(r).max())))
    if bad.size:
        k = bad[0]
        raise TubeError(
            f"a three-dimensional tube needs sections centred on the curve (lam_min = "
            f"-lam_max); at s = {s[k]:.6g} m, {_where(p[k])}, the midpoint offset is "
            f"mu = {mu[k]:.6g} m"
        )
    bad = np.flatnonzero(r <= 0.0)
    if bad.size:
        k = bad[0]
        raise TubeError(f"radius r_t = {r[k]:.6g} m <= 0 at s = {s[k]:.6g} m, {_where(p[k])}")
    bad = np.flatnonzero(r * kappa >= 1.0 - LOCAL_TOL)
    if bad.size:
        k = bad[0]
        raise TubeError(
            f"cross sections intersect locally (Assumption 1) at s = {s[k]:.6g} m, "
            f"{_where(p[k])}: r_t = {r[k]:.6g} m reaches the radius of curvature "
            f"1/kappa = {1.0 / kappa[k]:.6g} m"
        )
    _check_discs(curve, width)


def _check_discs(curve: Curve3D, width: Width) -> None:
    """Check 4 of the module docstring."""
    s = _grid(curve, width, CROSS_DS)  # type: ignore[arg-type]
    c, t, _, _, _ = curve.frame(s)
    r = width.section(s)[1]
    pairs = cKDTree(c).query_pairs(2.0 * float(r.max()), output_type="ndarray")
    if not len(pairs):
        return
    i, j = pairs[:, 0], pairs[:, 1]
    keep = np.abs(i - j) > 1
    i, j = i[keep], j[keep]
    gap = np.sqrt(np.sum((c[i] - c[j]) ** 2, axis=1))
    near = gap <= (r[i] + r[j]) * (1.0 + TOUCH)
    i, j = i[near], j[near]
    hit, at = _discs_meet(c[i], t[i], r[i], c[j], t[j], r[j])
    if not hit.any():
        return
    order = np.flatnonzero(hit)
    first = order[np.argmin(np.minimum(s[i[order]], s[j[order]]))]
    sa, sb = sorted((float(s[i[first]]), float(s[j[first]])))
    raise TubeError(
        f"cross sections intersect globally (Assumption 1): the section at s = {sa:.6g} m "
        f"meets the section at s = {sb:.6g} m near {_where(at[first])}"
    )


def _discs_meet(
    a: FloatArray, na: FloatArray, ra: FloatArray, b: FloatArray, nb: FloatArray, rb: FloatArray
) -> tuple[NDArray[np.bool_], FloatArray]:
    """Whether discs (centre, unit normal, radius; rows) meet, and a point of each meeting."""
    d = np.cross(na, nb)
    dd = np.sum(d * d, axis=1)
    parallel = dd < 1e-24
    safe = np.where(parallel, 1.0, dd)
    ha, hb = np.sum(na * a, axis=1), np.sum(nb * b, axis=1)
    x0 = (ha[:, None] * np.cross(nb, d) + hb[:, None] * np.cross(d, na)) / safe[:, None]
    u = d / np.sqrt(safe)[:, None]
    ta, tb = np.sum((a - x0) * u, axis=1), np.sum((b - x0) * u, axis=1)
    da2 = np.sum((a - x0) ** 2, axis=1) - ta * ta
    db2 = np.sum((b - x0) ** 2, axis=1) - tb * tb
    slack = TOUCH * np.maximum(ra, rb)
    wa = np.sqrt(np.maximum(ra * ra - da2, 0.0))
    wb = np.sqrt(np.maximum(rb * rb - db2, 0.0))
    reach = (da2 < ra * ra) & (db2 < rb * rb)
    lo, hi = np.maximum(ta - wa, tb - wb), np.minimum(ta + wa, tb + wb)
    hit = ~parallel & reach & (hi - lo > slack)
    at = x0 + (0.5 * (lo + hi))[:, None] * u
    coplanar = parallel & (np.abs(np.sum(na * (b - a), axis=1)) <= slack)
    gap = np.sqrt(np.sum((a - b) ** 2, axis=1))
    both = coplanar & (gap < (ra + rb) - slack)
    return hit | both, np.where(both[:, None], 0.5 * (a + b), at)
