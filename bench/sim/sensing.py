"""What the controller perceives under a robot model (METHODS.md 3.1): :class:`Perception`.

At a control step at time t the controller sees the swarm as it was at t - tau_d
(before t = tau_d: the start), by robot id, with Gaussian position errors and
dropouts, and neighbour sets computed from what is perceived:

- latency: a ring of the last tau_d / dt + 1 true states. The perceived swarm is the
  one in the tube at t - tau_d, so a robot that has arrived (or left the tube) stays
  visible (at its delayed positions) until its removal is perceived, tau_d later; it
  is commanded no more, but its neighbours still see it.
- ``shared`` noise: one error per robot per control step, N(0, sigma^2 I), drawn for
  every robot id (so a robot's error does not depend on who else is in the tube);
  every observer sees the same positions, and the neighbour pairs are found from them.
- ``per-observer`` noise: observer i perceives itself with its own error e_ii and each
  robot j with its own e_ij (independent, per control step). Robot j is i's neighbour
  when the perceived |q_i - q_j| is within the sensing radius R; candidates are the
  pairs within R + ``CANDIDATE_SIGMAS`` sigma of the delayed true positions (KD-tree),
  so a pair farther apart is missed with probability below exp(-36) ~ 2e-16.
- dropouts: each directed neighbour link i -> j is missed with probability p, per
  control step; a robot always knows its own position.
- velocities (robot models with a velocity state, for controllers that need them): the
  true velocities at t - tau_d, kept in a ring beside the positions, without noise; a
  directed view gives each observer its neighbours' as ``links_vel``.

Dimension: everything above is of vectors, for (M, 2) and (M, 3) swarms alike (METHODS.md
3.1, 2.10): an error N(0, sigma^2 I) has one independent component per coordinate, and the
sensing radius is a Euclidean one (a ball in 3-D); the 2-D draws and decisions are as ever.

Random streams: ``numpy.random.default_rng(SeedSequence(seed, spawn_key=(k,)))``, one
per purpose (k = 1 noise, 2 dropouts), so turning dropouts on leaves the noise draws
as they were, and neither repeats the start jitter of ``Scenario.perturbed(seed)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

import controllers
from bench.sim.metrics import row_norms
from bench.sim.robots import RobotModel
from controllers.neighbours import Neighbours, neighbours_from_pairs

CANDIDATE_SIGMAS = 12.0  # per-observer candidates: true distance within R + 12 sigma
NOISE_STREAM, DROPOUT_STREAM = 1, 2

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


@dataclass
class View:
    """The swarm as perceived at one control step.

    ids: robot ids in view, increasing (a superset of the robots still in the tube);
    positions: (n, dim) [m], each robot's perceived own position (dim 2 or 3, the tube's).
    Shared views (``links`` None) give every observer these positions and ``neighbours``,
    the pairs within R; directed views give observer a's neighbours as ``links_to[links_ptr[a] :
    links_ptr[a + 1]]`` (view indices) perceived at ``links_pos`` (rows alike).
    """

    ids: IntArray
    positions: FloatArray
    neighbours: Neighbours | None = None
    links_ptr: IntArray | None = None
    links_to: IntArray | None = None
    links_pos: FloatArray | None = None
    velocities: FloatArray | None = None  # (n, dim) [m/s], with ``velocities=True``
    links_vel: FloatArray | None = None  # directed views: the neighbours' velocities

    @property
    def directed(self) -> bool:
        return self.links_ptr is not None

    def mutual_pairs(self) -> Neighbours:
        """Unordered pairs whose two links both survived (cbf-central's pair rows)."""
        assert self.links_ptr is not None and self.links_to is not None
        n = len(self.ids)
        src = np.repeat(np.arange(n), np.diff(self.links_ptr))
        dst = self.links_to
        code = src.astype(np.int64) * n + dst
        back = dst.astype(np.int64) * n + src
        keep = (src < dst) & np.isin(code, back)
        return neighbours_from_pairs(n, np.column_stack([src[keep], dst[keep]]).astype(np.intp))


class Perception:
    """The perceived swarm under ``model``: :meth:`record` each true state, :meth:`view` it.

    start: (M, dim) true start positions [m] (dim 2 or 3); radius: the controller's sensing radius
    [m]; seed: the run's seed (0 for the preset's start); latency_steps: tau_d / dt.
    """

    def __init__(
        self,
        model: RobotModel,
        start: FloatArray,
        radius: float,
        seed: int,
        latency_steps: int,
    ) -> None:
        self.model, self.radius = model, float(radius)
        self.sigma = float(model.sensing_noise_m)
        m = len(start)
        self.delay = int(latency_steps)
        self.ring = np.repeat(np.asarray(start, dtype=float)[None], self.delay + 1, axis=0)
        self.v_ring = np.zeros_like(self.ring)  # velocities, at rest at the start
        self.removed_step = np.full(m, -1, dtype=np.int64)  # step of each removal, -1: none
        self.noise = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(NOISE_STREAM,)))
        self.drops = np.random.default_rng(
            np.random.SeedSequence(seed, spawn_key=(DROPOUT_STREAM,))
        )

    def record(
        self,
        k: int,
        positions: FloatArray,
        removed: IntArray,
        velocities: FloatArray | None = None,
    ) -> None:
        """The true state after step k: all positions (M, dim) by id; ids removed at k
        (arrived, or left the tube); the velocities (M, dim) [m/s] where the model has them."""
        self.ring[k % (self.delay + 1)] = positions
        if velocities is not None:
            self.v_ring[k % (self.delay + 1)] = velocities
        self.removed_step[removed] = k

    def view(self, k: int, velocities: bool = False) -> View:
        """What a controller call at time k dt perceives (the state recorded at k - tau_d/dt);
        with ``velocities``, the robots' velocities too (module docstring)."""
        out = self._view(k)
        if velocities:
            j = max(k - self.delay, 0)
            vel = self.v_ring[j % (self.delay + 1)]
            out.velocities = vel[out.ids]
            if out.links_to is not None:
                out.links_vel = out.velocities[out.links_to]
        return out

    def _view(self, k: int) -> View:
        j = max(k - self.delay, 0)
        true = self.ring[j % (self.delay + 1)]
        arr = self.removed_step
        ids = np.flatnonzero((arr < 0) | (arr > j))
        p = true[ids]
        m = self.model
        noisy = self.sigma > 0
        if not m.per_observer:
            if noisy:
                p = p + self.sigma * self.noise.standard_normal(true.shape)[ids]
            return View(ids, p, neighbours=controllers.find_neighbours(p, self.radius))
        own = p
        if noisy:  # shared: everyone's error; per-observer: each observer's own-position error
            own = p + self.sigma * self.noise.standard_normal(true.shape)[ids]
        src, dst, seen = self._links(p, own, noisy)
        if m.dropout > 0:
            kept = self.drops.random(len(src)) >= m.dropout
            src, dst, seen = src[kept], dst[kept], seen[kept]
        ptr = np.zeros(len(ids) + 1, dtype=np.intp)
        np.cumsum(np.bincount(src, minlength=len(ids)), out=ptr[1:])
        return View(ids, own, links_ptr=ptr, links_to=dst, links_pos=seen)

    def _links(
        self, true: FloatArray, own: FloatArray, noisy: bool
    ) -> tuple[IntArray, IntArray, FloatArray]:
        """Directed links (observer, neighbour) sorted by observer then neighbour, and the
        neighbour's position as the observer perceives it."""
        shared = self.model.noise_model == "shared" or not noisy
        if shared:  # everyone sees ``own``: the pairs within R, both directions
            pairs = controllers.find_neighbours(own, self.radius).pairs
            src = np.concatenate([pairs[:, 0], pairs[:, 1]])
            dst = np.concatenate([pairs[:, 1], pairs[:, 0]])
            order = np.lexsort((dst, src))
            src, dst = src[order], dst[order]
            return src, dst, own[dst]
        reach = self.radius + CANDIDATE_SIGMAS * self.sigma
        dim = true.shape[1]
        if len(true) < 2:
            empty = np.empty(0, dtype=np.intp)
            return empty, empty, np.empty((0, dim))
        cand = cKDTree(true).query_pairs(reach, output_type="ndarray").astype(np.intp)
        src = np.concatenate([cand[:, 0], cand[:, 1]])
        dst = np.concatenate([cand[:, 1], cand[:, 0]])
        order = np.lexsort((dst, src))
        src, dst = src[order], dst[order]
        seen = true[dst] + self.sigma * self.noise.standard_normal((len(src), dim))
        near = row_norms(own[src] - seen) <= self.radius
        return src[near], dst[near], seen[near]
