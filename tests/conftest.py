"""Shared fixtures: a straight-channel test double of ``tube.Tube``, a tiny scenario, the
controller test doubles (tests/doubles.py) registered by name, reference curves (sine and
gazebo spline arc lengths by quadrature) and synthetic result tables from closed-form time
models (no timing is measured). Also the plumbing of the parallel run (pytest-xdist, the
Makefile's ``-n logical --dist loadgroup``): which tests share a worker, which start first,
and numba's kernels compiled once, before any worker needs them."""

from __future__ import annotations

import contextlib
import fcntl
import functools
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import bench  # noqa: F401  (first: it turns numpy's AVX-512 kernels off, METHODS.md 4.6)

# isort: split
import numpy as np
import pandas as pd
import pytest
from numpy.typing import ArrayLike
from scipy.integrate import IntegrationWarning, quad
from scipy.interpolate import CubicSpline

import controllers
from bench.sim.scenarios import Scenario
from bench.tables.schema import NA, ROBUSTNESS, SAFETY, TIMING, cell_key_strings, normalize
from bench.timing.store import SampleStore
from tube import Frame
from tube.frame import FramePoint


class StraightTube:
    """The channel 0 <= x <= length, |y| <= half_width [m]: closed-form tube queries.

    Only the queries the runner, metrics, scenario checks and the controllers use
    (those of ``controllers.TubeLike`` for the APF and CBF ones). The
    finishing line is x = length; boundary distance is to the two walls
    y = +-half_width: d_t = W - |y|, grad d_t = (0, -sign y) (METHODS.md 2 with kappa = 0,
    constant width), r_s' = r_s. On the centre line y = 0, where |y| has no gradient,
    grad d_t is the y >= 0 side's, (0, -1), and u = (0, sign y) is 0.
    """

    def __init__(self, length: float = 6.0, half_width: float = 1.5) -> None:
        self.length = float(length)
        self.half_width = float(half_width)

    def project(self, points: ArrayLike) -> Frame:
        p = np.asarray(points, dtype=float)
        one, zero = np.ones(len(p)), np.zeros(len(p))
        sig = np.where(p[:, 1] >= 0.0, 1.0, -1.0)
        return Frame(
            s=p[:, 0].copy(),
            t=np.stack([one, zero], 1),
            n=np.stack([zero, one], 1),
            lam=p[:, 1].copy(),
            kappa=zero,
            r_t=self.half_width * one,
            mu=zero,
            m=np.stack([p[:, 0], zero], 1),
            d_t=self.half_width - np.abs(p[:, 1]),
            grad_d_t=np.stack([zero, -sig], 1),
            u=np.stack([zero, np.where(p[:, 1] == 0.0, 0.0, sig)], 1),
        )

    def project_one(self, x: float, y: float) -> FramePoint:
        """``project`` of the one point (x, y) as floats, with the same signs."""
        sig = 1.0 if y >= 0.0 else -1.0
        u = float((y > 0) - (y < 0))
        w = self.half_width
        return FramePoint(
            x, 1.0, 0.0, 0.0, 1.0, y, 0.0, w, 0.0, x, 0.0, w - abs(y), 0.0, -sig, 0.0, u
        )

    def modified_safety_radius(self, r_s: float) -> float:
        return r_s

    def length_to_finish(self, points: Any, frame: Frame | None = None) -> np.ndarray:
        return np.asarray(points, dtype=float)[:, 0] - self.length

    def boundary_distance(self, points: Any, frame: Frame | None = None) -> np.ndarray:
        return self.half_width - np.abs(np.asarray(points, dtype=float)[:, 1])

    def contains(self, points: Any, margin: float = 0.0) -> np.ndarray:
        p = np.asarray(points, dtype=float)
        return (p[:, 0] >= 0) & (self.boundary_distance(p) >= margin)

    def point_at(self, s: Any, lam: Any) -> np.ndarray:
        return np.column_stack([np.asarray(s, dtype=float), np.asarray(lam, dtype=float)])

    def outline(self, ds: float = 0.05) -> dict[str, np.ndarray]:
        s = np.linspace(0.0, self.length, max(2, int(self.length / ds) + 1))
        zero, w = np.zeros_like(s), np.full_like(s, self.half_width)
        return {
            "s": s,
            "center": np.column_stack([s, zero]),
            "wall_min": np.column_stack([s, -w]),
            "wall_max": np.column_stack([s, w]),
        }


@pytest.fixture
def straight_tube() -> StraightTube:
    return StraightTube()


@pytest.fixture
def make_straight_tube() -> Callable[..., StraightTube]:
    """Factory: ``StraightTube(length, half_width)`` of another size [m]."""
    return StraightTube


@pytest.fixture
def tiny() -> Callable[..., Scenario]:
    """Factory: a scenario in a 6 m x 3 m straight channel; positions default to 3 robots."""

    def make(positions: Any = ((1.0, -0.6), (1.0, 0.6), (2.0, 0.0)), **kw: Any) -> Scenario:
        kw.setdefault("v_max", 1.0)
        kw.setdefault("r_s", 0.2)
        kw.setdefault("r_a", 0.4)
        return Scenario("tiny", StraightTube(), np.asarray(positions, dtype=float), **kw)  # type: ignore[arg-type]

    return make


@pytest.fixture
def register_double() -> Iterator[Callable[..., str]]:
    """``register_double(cls, name=cls.name)``: a controller double (tests/doubles.py)
    registered by name for the test (``controllers.create(name, ...)``, a scenario's
    params), unregistered after it; returns the name."""
    names: list[str] = []

    def add(cls: type[controllers.Controller], name: str | None = None) -> str:
        key = name or cls.name
        controllers.register(key, cls)
        names.append(key)
        return key

    yield add
    for key in names:
        controllers.unregister(key)


# -- reference curves (tests/test_tube_curve.py, tests/test_tube_geometry.py) -------------
GAZEBO = [(17.0, 0.0), (20.0, 0.0), (32.0, -8.0), (41.0, 0.0), (31.0, 7.0)]  # METHODS.md 2


def _sine_arc_length(a: float, period: float, x: float) -> float:
    w = 2 * math.pi / period
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IntegrationWarning)
        return quad(lambda u: math.hypot(1.0, a * w * math.cos(w * u)), 0.0, x, epsabs=1e-13)[0]


def _spline_arc_length(spline: CubicSpline, knots: np.ndarray, v: float) -> float:
    ends = np.append(knots[knots < v], v)
    speed = lambda w: float(np.hypot(*spline(w, 1)))  # noqa: E731
    return sum(quad(speed, a, b, epsabs=1e-13)[0] for a, b in zip(ends, ends[1:], strict=False))


@pytest.fixture
def sine_arc_length() -> Callable[[float, float, float], float]:
    """(a, period, x) -> arc length of y = a sin(2 pi x / period) from 0 to x, by quad [m]."""
    return _sine_arc_length


@pytest.fixture
def gazebo_waypoints() -> np.ndarray:
    """The gazebo-waypoints preset's waypoints, written out independently [m]."""
    return np.array(GAZEBO)


@pytest.fixture
def gazebo_spline(gazebo_waypoints: np.ndarray) -> tuple[CubicSpline, np.ndarray]:
    """scipy's natural cubic spline through the gazebo waypoints, chord-length parameter."""
    pts = gazebo_waypoints
    u = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))))
    return CubicSpline(u, pts, bc_type="natural"), u


@pytest.fixture
def spline_arc_length() -> Callable[[CubicSpline, np.ndarray, float], float]:
    """(spline, knots, v) -> arc length from 0 to parameter v, by quad piece by piece
    (never across a knot) [m]."""
    return _spline_arc_length


# -- synthetic result tables (tests/test_claims.py, tests/test_report.py) -----------------
Model = Callable[[float, float], float]  # (M, density) -> median per robot call or per step [us]

# Defaults: APF cheap and nearly constant, CBF central growing like M^1.5, both distributed flat.
MODELS: dict[str, Model] = {
    "apf-central": lambda m, d: 80.0 + 0.5 * m,  # per step
    "apf-distributed": lambda m, d: 30.0 * d,  # per robot call
    "cbf-central": lambda m, d: 400.0 + 2.0 * m**1.5,  # per step
    "cbf-distributed": lambda m, d: 150.0 * d,  # per robot call
}
SPLIT = {  # geometry, build, solve, overhead fractions of the median
    "apf": (0.3, 0.5, math.nan, 0.2),
    "cbf": (0.1, 0.3, 0.5, 0.1),
}
SOLVER = {"apf": NA, "cbf-central": "osqp", "cbf-distributed": "daqp"}
RELAX = {"apf": NA, "cbf-central": "none", "cbf-distributed": "quadratic"}


def _row(
    method: str, unit: str, view: str, m: int, d: float, t: float, **over: object
) -> dict[str, object]:
    controller = "apf" if method.startswith("apf") else method
    mode = "centralized" if method.endswith("central") else "distributed"
    geo, build, solve, over_ = SPLIT["apf" if controller == "apf" else "cbf"]
    row: dict[str, object] = {
        "scenario": "dense",
        "density": d,
        "controller": controller,
        "impl": "python",
        "mode": mode,
        "unit": unit,
        "view": view,
        "solver": SOLVER[controller],
        "warm": NA if controller == "apf" else "warm",
        "relax": RELAX[controller],
        "gamma_m": math.nan if controller == "apf" else 5.0,
        "gamma_t": math.nan if controller == "apf" else 5.0,
        "tol": math.nan if controller == "apf" else 1e-6,
        "pairs": "neighbours" if controller == "cbf-central" else NA,
        "free_check": NA,
        "robots": m,
        "states": 40,
        "states_from": "apf",
        "repeat": 0,
        "decompose": NA,
        "calls": 40 if unit == "step" else 40 * m,
        "median_us": t,
        "mean_us": 1.1 * t,
        "p5_us": 0.9 * t,
        "p95_us": 1.3 * t,
        "max_us": 2.0 * t,
        "geometry_median_us": geo * t,
        "build_median_us": build * t,
        "solve_median_us": solve * t,
        "overhead_median_us": over_ * t,
        "sense_median_us": 0.01 * m,
        "iterations_median": math.nan if controller == "apf" else 12.0,
        "setups": 0 if controller == "apf" else 1,
        "infeasible": 0,
        "failed": 0,
        "budget_hit": False,
        "commit": "abc1234",
        "host": "testhost",
        "timestamp": "2025-01-01T00:00:00",
    }
    row.update(over)
    return row


def _synthetic_timing(
    robots: Sequence[int] = (5, 10, 20, 50, 100, 200, 500),
    models: dict[str, Model] | None = None,
    methods: Sequence[str] = tuple(MODELS),
    density: float = 1.0,
    density_variation: Sequence[float] = (0.5, 2.0),
    density_m: int = 100,
    qp_max_robots: int | None = 200,
    extra_solvers: dict[str, Sequence[str]] | None = None,
    infeasible: int = 0,
) -> pd.DataFrame:
    """A TIMING table from closed-form models (see ``MODELS``), schema-normalized.

    Per method and M: units step and robot, views replay and closed_loop (1.05x).
    QP controllers stop at ``qp_max_robots``; the density variation adds rows at
    ``density_m``; ``extra_solvers`` adds solver-comparison cells at M = 20 and 100.
    """
    models = {**MODELS, **(models or {})}
    rows: list[dict[str, object]] = []

    def add(method: str, m: int, d: float, scale: float = 1.0, **over: object) -> None:
        t = models[method](float(m), d) * scale
        central = method.endswith("central")
        per_step = t if central else 1.2 * t
        per_robot = t / m if central else t
        for view, f in (("replay", 1.0), ("closed_loop", 1.05)):
            inf = infeasible if method.startswith("cbf") else 0
            rows.append(_row(method, "step", view, m, d, per_step * f, infeasible=inf, **over))
            rows.append(_row(method, "robot", view, m, d, per_robot * f, infeasible=inf, **over))

    for method in methods:
        for m in robots:
            if method.startswith("cbf") and qp_max_robots is not None and m > qp_max_robots:
                continue
            add(method, m, density)
        if method.endswith("distributed"):
            for d in density_variation:
                add(method, density_m, d)
    for ctrl, solvers in (extra_solvers or {}).items():
        for solver in solvers:
            for m in (20, 100):
                add(ctrl, m, density, scale=1.7, solver=solver)
                add(ctrl, m, density, scale=2.0, solver=solver, warm="cold")
    return normalize(pd.DataFrame(rows), TIMING)


def _synthetic_safety(infeasible_runs: int = 0, seeds: int = 3) -> pd.DataFrame:
    """A SAFETY table: three controllers on paper-sine; the first runs of cbf-central infeasible."""
    rows = []
    rng = np.random.default_rng(0)
    for ctrl, relax in (("apf", NA), ("cbf-central", "none"), ("cbf-distributed", "quadratic")):
        for seed in range(seeds):
            inf = 1 if (ctrl == "cbf-central" and seed < infeasible_runs) else 0
            rows.append(
                {
                    "scenario": "paper-sine",
                    "controller": ctrl,
                    "solver": SOLVER[ctrl],
                    "relax": relax,
                    "gamma_m": math.nan if ctrl == "apf" else 5.0,
                    "gamma_t": math.nan if ctrl == "apf" else 5.0,
                    "pairs": "neighbours" if ctrl == "cbf-central" else NA,
                    "seed": seed,
                    "cbf_order": 1,
                    "arrived": 20,
                    "total": 20,
                    "last_arrival_s": 20.0 + seed,
                    "min_pair_margin_m": 0.05 + 0.01 * seed,
                    "min_boundary_margin_m": 0.1 + 0.02 * rng.random(),
                    "violation_steps": 0,
                    "max_penetration_m": 0.0,
                    "solves": 0 if ctrl == "apf" else 2000 + inf,
                    "infeasible": inf,
                    "infeasible_pair": 0,
                    "failed": 0,
                    "recoveries": inf,
                    "brakes": 0,
                    "max_slack": 0.02 if relax == "quadratic" else 0.0,
                    "recovery_time_share": 0.0 if not inf else 0.1,
                    "recovery_cost_factor": math.nan if not inf else 2.0,
                    "chatter_mps2": 1.0,
                    "reversal_share": 0.01,
                    "throughput_robots_per_s": 1.0,
                    "stalled": False,
                    "timeout": False,
                    "mean_speed_mps": 1.5,
                    "progress_speed_mps": 1.2,
                    "path_length_m": 35.0,
                    "commit": "abc1234",
                    "host": "testhost",
                    "timestamp": "2025-01-01T00:00:00",
                }
            )
    return normalize(pd.DataFrame(rows), SAFETY)


def _synthetic_robustness(seeds: int = 2) -> pd.DataFrame:
    """A ROBUSTNESS table on tello-lab: apf and cbf-central, the ideal robot and a latency
    of 0.05 s; the CBF's latency runs violate."""
    from bench.sim.robots import IDEAL, RobotModel

    rows = []
    for model in (IDEAL, RobotModel(latency_s=0.05)):
        for ctrl, solver, relax in (("apf", NA, NA), ("cbf-central", "osqp", "none")):
            cbf = ctrl != "apf"
            for seed in range(seeds):
                bad = cbf and model.latency_s > 0
                row = {c: 0 for c in ROBUSTNESS.measures}
                row.update(
                    scenario="tello-lab",
                    controller=ctrl,
                    solver=solver,
                    relax=relax,
                    gamma_m=5.0 if cbf else math.nan,
                    gamma_t=5.0 if cbf else math.nan,
                    margin=0.0 if cbf else math.nan,
                    pairs="neighbours" if cbf else NA,
                    **model.settings(0.01),
                    dt=0.01,
                    seed=seed,
                    arrived=6,
                    total=6,
                    last_arrival_s=16.0 + seed,
                    min_pair_margin_m=-0.01 if bad else 0.05 + 0.01 * seed,
                    min_boundary_margin_m=0.01,
                    violation_steps=7 if bad else 0,
                    max_penetration_m=0.01 if bad else 0.0,
                    chatter_mps2=2.0,
                    progress_speed_mps=0.5,
                    stalled=False,
                    timeout=False,
                    commit="abc1234",
                    host="testhost",
                    timestamp="2025-01-01T00:00:00",
                )
                rows.append(row)
    return normalize(pd.DataFrame(rows), ROBUSTNESS)


@pytest.fixture(scope="session")
def synthetic_robustness() -> Callable[..., pd.DataFrame]:
    """Factory: a ROBUSTNESS table (``_synthetic_robustness``)."""
    return _synthetic_robustness


def _synthetic_run(
    models: dict[str, Model],
    robots: Sequence[int] = (5, 10, 20, 50, 100, 200, 500, 1000),
    *,
    noise: float = 0.05,
    passes: int = 3,
    states: int = 20,
    calls_per_state: int = 4,
    drift: float = 0.0,
    densities: Sequence[float] = (),
    density_m: int = 100,
    families: Sequence[str] = ("apf",),
    budget_hit: Callable[[str, int], bool] | None = None,
    episodes: dict[tuple[int, int], float] | None = None,
    seed: int = 0,
) -> tuple[pd.DataFrame, SampleStore]:
    """A TIMING table with the raw samples behind it, from closed-form models (us).

    models: method key (``bench.claims`` Method keys, e.g. ``cbf-central-all``,
    ``cbf-distributed-compiled``) ->
    (M, density) -> median per step (centralized) or per robot call (distributed).
    Each value is the model times lognormal noise (sigma ``noise``) times a per-pass
    factor exp(drift * normal); distributed states hold ``calls_per_state`` robot
    calls (a stand-in for M). Rows are ``summarize_pass`` of the samples, so table
    and samples agree. Split: SPLIT fractions of each call. episodes: (pass, M) -> a
    factor on every method there (a slowdown of the machine while that pass timed M).
    """
    from bench import claims
    from bench.timing.samples import Samples
    from bench.timing.summary import summarize_pass

    methods = {m.key: m for m in claims.ALL_METHODS}
    rng = np.random.default_rng(seed)
    store = SampleStore()
    cell_passes: dict[str, list[Samples]] = {}
    rows: list[dict[str, object]] = []
    cells = [(key, m, 1.0) for key in models for m in robots]
    cells += [
        (key, density_m, d)
        for key in models
        if methods[key].mode == "distributed"
        for d in densities
    ]
    for family in families:
        for rep in range(passes):
            factor = float(np.exp(drift * rng.normal()))
            for key, m, d in cells:
                method = methods[key]
                central = method.mode == "centralized"
                per_state = 1 if central else calls_per_state
                t = models[key](float(m), d) * factor * (episodes or {}).get((rep, m), 1.0)
                values = t * np.exp(noise * rng.normal(size=states * per_state))
                geo, build, solve, _ = SPLIT["apf" if method.controller == "apf" else "cbf"]
                ns = np.round(values * 1e3).astype(np.int64)
                s = Samples(
                    mode=method.mode,
                    per="step" if central else "robot",
                    total_ns=ns,
                    geometry_ns=np.round(ns * geo).astype(np.int64),
                    build_ns=np.round(ns * build).astype(np.int64),
                    solve_ns=np.round(ns * np.nan_to_num(solve)).astype(np.int64),
                    iterations=np.zeros(len(ns)),
                    setup=np.zeros(len(ns), dtype=bool),
                    infeasible=np.zeros(len(ns)),
                    failed=np.zeros(len(ns)),
                    robots=np.full(len(ns), m),
                    step=np.repeat(np.arange(states), per_state),
                    sense_ns=np.full(states, 1000),
                    state_robots=np.full(states, m),
                    state_pairs=np.full(states, int(m * 2 * d)),
                    budget_hit=bool(budget_hit and budget_hit(key, m)),
                )
                name = key.removesuffix("-compiled").removesuffix("-all").removesuffix("-certified")
                name = name.removesuffix("-decomposed").removesuffix("-free")
                base = _row(name, "step", "replay", m, d, t)
                cell = {c: base[c] for c in TIMING.cell_key}
                cell.update(pairs=method.pairs, states_from=family, repeat=rep, density=d)
                cell.update(impl=method.impl, decompose=method.decompose)
                cell.update(free_check=method.free_check)
                # a cell holds both call modes of a controller (apf's centralized and
                # distributed passes share its key): keep each, as the timing job does
                cell_passes.setdefault(cell_key_strings([cell], TIMING)[0], []).append(s)
                for unit in ("step", "robot"):
                    row = {**base, **cell, "mode": method.mode, "unit": unit, "states": states}
                    row.update(summarize_pass(s, unit), budget_hit=s.budget_hit)
                    rows.append(row)
    for text, passes in cell_passes.items():
        store.add(text, passes)
    return normalize(pd.DataFrame(rows), TIMING), store


@pytest.fixture(scope="session")
def synthetic_run() -> Callable[..., tuple[pd.DataFrame, SampleStore]]:
    """Factory: a TIMING table and its raw samples from closed-form models (``_synthetic_run``)."""
    return _synthetic_run


@pytest.fixture(scope="session")
def synthetic_timing() -> Callable[..., pd.DataFrame]:
    """Factory: a TIMING table from closed-form models (``_synthetic_timing``)."""
    return _synthetic_timing


@pytest.fixture(scope="session")
def synthetic_safety() -> Callable[..., pd.DataFrame]:
    """Factory: a SAFETY table (``_synthetic_safety``)."""
    return _synthetic_safety


REFERENCE = Path(__file__).resolve().parents[1] / "results" / "reference"


SYNTHETIC_MODELS: dict[str, Model] = {  # the HTML tests' folders (report_folders)
    "apf-central": lambda m, d: 200.0 + 0.5 * m,
    "cbf-central": lambda m, d: 2000.0 + 8.0 * m,
    "apf-distributed": lambda m, d: 8.0,
    "cbf-distributed": lambda m, d: 27.0,
    "apf-central-compiled": lambda m, d: 20.0 + 0.3 * m,
    "apf-distributed-compiled": lambda m, d: 0.5,
    "cbf-distributed-compiled": lambda m, d: 1.2,
}


def write_synthetic_timing(folder: Path, scale: float = 1.0, seed: int = 0) -> None:
    """timing.csv and samples/ of the HTML tests' synthetic folder in ``folder``: every
    model of ``SYNTHETIC_MODELS`` times ``scale``, the noise drawn from ``seed``."""
    from bench import files

    models = {k: (lambda m, d, f=f: scale * f(m, d)) for k, f in SYNTHETIC_MODELS.items()}
    timing, store = _synthetic_run(
        models, robots=(5, 50, 500), families=("apf", "cbf-central"), states=6, passes=2, seed=seed
    )
    files.write_csv(folder / "timing.csv", timing)
    store.save(folder / "samples")


@pytest.fixture(scope="session")
def report_folders(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Two results folders for the HTML report (tests/test_html_*.py): ``reference``, a
    copy of the committed results/reference, and ``synthetic``, a tiny folder with every
    input (raw samples of two state families and both implementations, safety,
    robustness, environment) and a GIF animation."""
    from PIL import Image

    from bench import files

    ref = tmp_path_factory.mktemp("html") / "reference"
    shutil.copytree(REFERENCE, ref)
    syn = tmp_path_factory.mktemp("html") / "synthetic"
    write_synthetic_timing(syn)
    files.write_csv(syn / "safety.csv", _synthetic_safety(infeasible_runs=1, seeds=3))
    files.write_csv(syn / "robustness.csv", _synthetic_robustness())
    files.write_json(syn / "environment.json", {"cpu": "test CPU", "cores": 2, "commit": "abc"})
    frames = [Image.new("RGB", (40, 20), (40 * i, 80, 160)) for i in range(3)]
    (syn / "figures").mkdir(parents=True, exist_ok=True)
    frames[0].save(syn / "figures" / "animation.gif", save_all=True, append_images=frames[1:])
    return {"reference": ref, "synthetic": syn}


# REPORT.md's sections 1 and 4, which a report of a copy of its folder must give again
REBUILT_SECTIONS = (("## 1. Calculation speed", "## 2."), ("## 4. The paper's claims", "## 5."))
# the links section 1 ends with to the two timing figures (``bench.report.speed``)
TIMING_FIGURE_LINKS = re.compile(r"\n\n!\[[^\]\n]*\]\(figures/timing(?:_breakdown)?\.png\)")


def rebuilt_sections(report: str, rebuilt: str) -> list[tuple[str, str]]:
    """(want, got) of each of ``REBUILT_SECTIONS``: from ``report`` (a REPORT.md written
    with its figures) and ``rebuilt`` (``build_report(..., figures=False)`` of a copy of its
    folder: the same text, but no figure is drawn, so section 1 does not end with the
    links to the two timing figures; they are taken out of ``report``'s, which must hold
    both)."""
    out = []
    for start, end in REBUILT_SECTIONS:
        want = report[report.index(start) : report.index(end)]
        if start.startswith("## 1."):
            want, links = TIMING_FIGURE_LINKS.subn("", want)
            assert links == 2, f"{start}: {links} timing figure links, not 2"
        out.append((want, rebuilt[rebuilt.index(start) : rebuilt.index(end)]))
    return out


@pytest.fixture(scope="session")
def reference_inputs(report_folders: dict[str, Path]) -> Callable[[], Any]:
    """``reference_inputs()``: ``bench.report.inputs.load`` of ``report_folders["reference"]``
    (the copy of results/reference: its tables, records and the claims judged on them),
    read on the first call and shared for the session by the users of the reference
    folder: its REPORT.md rebuilt (tests/test_reference_rebuild.py), the docs' generated
    blocks (tests/test_doc_figures.py) and its REPORT.html (``report_page``). Read-only:
    none of them may change it."""
    from bench.report import inputs

    return functools.cache(lambda: inputs.load(report_folders["reference"]))


@pytest.fixture(scope="session")
def report_page(
    report_folders: dict[str, Path], reference_inputs: Callable[[], Any]
) -> Callable[[str], Path]:
    """``report_page(name)``: REPORT.html of ``report_folders[name]``
    (``bench.report.html_page.write_html``), written once per session and shared by
    tests/test_html_report.py and tests/test_html_browser.py; the reference folder's from
    ``reference_inputs``."""
    from bench.report import html_page

    pages: dict[str, Path] = {}

    def get(name: str) -> Path:
        if name not in pages:
            got = reference_inputs() if name == "reference" else None
            pages[name] = html_page.write_html(report_folders[name], inputs=got)
        return pages[name]

    return get


# -- the parallel run (pytest-xdist: the Makefile's -n logical --dist loadgroup) ----------
# Shared fixtures: a module's tests share a worker when any of them uses a module-scoped
# fixture (built once, not once per worker), and so do the users of the expensive session
# fixtures named here (by group name) and the modules named here. Order, in the workers:
# the bench's end-to-end run first (minutes: it must not become the tail), then the other
# slow-marked tests, then the groups, then the rest, each in collection order.
# (a fixture built on one, as reference_inputs and report_page on report_folders, counts)
SHARED_SESSION_FIXTURES = {"report_folders": "report-folders"}
SHARED_MODULES = ("tests/test_claims_coverage.py",)  # their tests share a functools.cache
FIRST = ("tests/test_bench_command.py::test_bench_quick_end_to_end",)
# numba's kernels: the controller process compiles them (``python -m controllers.compiled``,
# as the bench's own warm-up) while the workers start on other tests; a worker's first
# kernel load waits for it (the cache check, ``controllers.compiled.cache``, is the step
# before every kernel load), so no two processes compile the same kernels at once, and
# the stale-cache drop has run before any worker loads a kernel.
KERNELS_READY = "TUBEBENCH_TEST_KERNELS_READY"  # env: the file written when that is done
KERNELS_WAIT_S = 900.0  # the longest a worker waits for it [s]; then it compiles itself
_WARMUP = pytest.StashKey[subprocess.Popen[bytes]]()  # the controller's compiling child


def _module_group(items: list[pytest.Item]) -> str | None:
    """The xdist group of one module's tests, or None when nothing they use is shared."""
    module = items[0].nodeid.split("::")[0]
    shared = module if module in SHARED_MODULES else None
    for item in items:
        info = getattr(item, "_fixtureinfo", None)
        if info is None:
            continue
        for name in info.names_closure:
            if name in SHARED_SESSION_FIXTURES:
                return SHARED_SESSION_FIXTURES[name]
        if any(defs and defs[-1].scope == "module" for defs in info.name2fixturedefs.values()):
            shared = module
    return shared


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if not config.pluginmanager.hasplugin("xdist"):  # -p no:xdist: no groups to make
        return
    modules: dict[str, list[pytest.Item]] = {}
    for item in items:
        modules.setdefault(item.nodeid.split("::")[0], []).append(item)
    for its in modules.values():
        group = _module_group(its)
        if group is not None:
            for item in its:
                item.add_marker(pytest.mark.xdist_group(group))
    if hasattr(config, "workerinput"):  # a serial run keeps the collection order

        def rank(item: pytest.Item) -> int:
            if item.nodeid.startswith(FIRST):
                return 0
            if item.get_closest_marker("slow"):
                return 1
            return 2 if item.get_closest_marker("xdist_group") else 3

        items.sort(key=rank)


def pytest_sessionstart(session: pytest.Session) -> None:
    """In the controller of a parallel run: compile the kernels in a child process."""
    config = session.config
    if hasattr(config, "workerinput") or not getattr(config.option, "numprocesses", None):
        return
    ready = Path(tempfile.mkdtemp(prefix="tubebench-kernels-")) / "ready"
    os.environ[KERNELS_READY] = str(ready)  # the workers start after this hook
    child = subprocess.Popen(
        [sys.executable, "-m", "controllers.compiled"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )

    def done() -> None:
        code = child.wait()
        with contextlib.suppress(OSError):  # the folder is gone after an interrupted run
            ready.write_text(str(code))

    threading.Thread(target=done, daemon=True).start()
    config.stash[_WARMUP] = child


def pytest_sessionfinish(session: pytest.Session) -> None:
    child = session.config.stash.get(_WARMUP, None)
    if child is None:
        return
    if child.poll() is None:  # an interrupted run
        child.kill()
        child.wait()
    shutil.rmtree(Path(os.environ[KERNELS_READY]).parent, ignore_errors=True)


def wait_for_kernels() -> None:
    """Wait until the controller's kernel compile is done (at once outside a parallel run)."""
    path = os.environ.get(KERNELS_READY)
    if not path:
        return
    deadline = time.monotonic() + KERNELS_WAIT_S
    while not os.path.exists(path) and time.monotonic() < deadline:
        time.sleep(0.2)


def _lock_numba_cache_saves(lock: Path) -> None:
    """numba saves a kernel by reading its cache index, adding the entry and writing index
    and data file, with no lock between processes: two workers saving two signatures of
    one kernel at once could pair one's index entry with the other's data file. One lock
    file around every save of this worker (and of the others, which take the same)."""
    from numba.core import caching

    save = caching.IndexDataCacheFile.save

    def locked(self: Any, key: Any, data: Any) -> None:
        with open(lock, "a") as f:
            fcntl.flock(f, fcntl.LOCK_EX)
            save(self, key, data)

    caching.IndexDataCacheFile.save = locked  # type: ignore[method-assign]


def pytest_configure(config: pytest.Config) -> None:
    """In a worker of a parallel run: its first kernel load waits for the compile."""
    path = os.environ.get(KERNELS_READY)
    if not hasattr(config, "workerinput") or not path:
        return
    from controllers.compiled import cache

    drop = cache.drop_stale_cache
    first = threading.Lock()
    pending = [True]

    def gated(folder: Path = cache.FOLDER) -> bool:
        with first:
            if pending:
                wait_for_kernels()
                _lock_numba_cache_saves(Path(path).with_name("numba-save.lock"))
                pending.clear()
        return drop(folder)

    cache.drop_stale_cache = gated  # type: ignore[assignment]


@pytest.fixture
def kernels_ready() -> None:
    """For a test whose child processes load kernels: the parallel run's compile is done."""
    wait_for_kernels()
