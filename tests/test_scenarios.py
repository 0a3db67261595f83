"""Scenarios: presets (exact numbers of METHODS.md 2), Assumption 2-3 checks, dense family, TOML."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from doubles import Still
from scipy.spatial import cKDTree

import tube
from bench.sim import scenarios
from bench.sim.scenarios import ScenarioError

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "scenario.toml"


# -- Assumption 2-3 and input checks (straight-channel double) ----------------
def test_tiny_scenario_is_accepted(tiny):
    sc = tiny()
    assert sc.robots == 3 and sc.v_max.tolist() == [1.0, 1.0, 1.0]
    assert sc.dt == 0.01 and sc.t_max == 120.0 and sc.eps_0 == 1e-3
    with pytest.raises(ValueError):
        sc.positions[0, 0] = 9.0  # read-only


@pytest.mark.parametrize(
    ("positions", "kw", "match"),
    [
        ([(1.0, 0.0), (1.3, 0.0)], {}, r"Assumption 3.*robots 0 and 1 at 0.3 m"),
        ([(1.0, 0.0), (1.0, 0.0)], {}, r"Assumption 3.*robots 0 and 1 at 0 m"),
        ([(1.0, 0.0), (2.0, 1.4)], {}, r"safety disc.*Assumption 2.*robot 1 at \(2, 1.4\)"),
        ([(1.0, 0.0), (2.0, 2.0)], {}, r"Assumption 2.*robot 1"),  # outside the walls
        ([(1.0, 0.0), (6.5, 0.0)], {}, r"beyond the finishing line.*robot 1 at \(6.5, 0\)"),
        ([(1.0, 0.0), (np.nan, 0.0)], {}, r"not finite.*robot 1"),
        ([(1.0, 0.0, 0.0)], {}, r"shape \(M, 2\), got \(1, 3\)"),
        ([1.0, 0.0], {}, r"shape \(M, 2\)"),
        (np.empty((0, 2)), {}, r"empty"),
        ([(1.0, 0.0)], {"r_a": 0.2}, r"r_a must exceed r_s"),
        ([(1.0, 0.0)], {"r_a": 0.1}, r"r_a must exceed r_s"),
        ([(1.0, 0.0)], {"v_max": 0.0}, r"v_max.*robot 0"),
        ([(1.0, 0.0), (2.0, 0.0)], {"v_max": [1.0, -1.0]}, r"v_max.*robot 1"),
        ([(1.0, 0.0)], {"v_max": [1.0, 2.0]}, r"v_max must be a number or one per robot"),
        ([(1.0, 0.0)], {"r_s": -0.1}, r"r_s must be positive"),
        ([(1.0, 0.0)], {"dt": 0.0}, r"dt must be positive"),
    ],
)
def test_bad_scenarios_are_rejected(tiny, positions, kw, match):
    with pytest.raises(ScenarioError, match=match):
        tiny(positions=positions, **kw)


def test_many_faults_are_summarized(tiny):
    p = [(1.0, 0.0)] + [(1.0 + 0.1 * k, 0.0) for k in range(1, 9)]
    with pytest.raises(ScenarioError, match=r"and \d+ more pairs"):
        tiny(positions=p)


def test_errors_are_value_errors():
    assert issubclass(ScenarioError, ValueError)


def test_unknown_name_lists_known_ones():
    with pytest.raises(ScenarioError, match=r"unknown scenario 'nope'; known: paper-sine, "):
        scenarios.get("nope")
    assert scenarios.names() == [
        "paper-sine",
        "gazebo-waypoints",
        "tello-lab",
        "dense",
        "crowd",
        "squeeze",
    ]


def test_unknown_parameter_names_the_accepted_ones():
    with pytest.raises(ScenarioError, match=r"no parameter speed; accepted: robots, density"):
        scenarios.get("dense", speed=2)
    with pytest.raises(
        ScenarioError, match=r"'tello-lab' has no parameter robots; it accepts none"
    ):
        scenarios.get("tello-lab", robots=3)


# -- perturbation ---------------------------------------------------------------
def test_perturbed_is_seeded_bounded_and_valid(tiny):
    # robot 1 sits 0.21 m from the wall (r_s = 0.2): most jitters toward it must be redrawn
    sc = tiny(positions=[(1.0, -0.6), (1.0, 1.29), (2.0, 0.0)])
    a, b, c = sc.perturbed(3), sc.perturbed(3), sc.perturbed(4)
    assert np.array_equal(a.positions, b.positions)
    assert not np.array_equal(a.positions, c.positions)
    shift = np.hypot(*(a.positions - sc.positions).T)
    assert (shift <= 0.05 + 1e-15).all() and (shift > 0).all()
    assert a.seed == 3 and sc.seed is None and a.name == sc.name
    for seed in range(30):  # every draw keeps Assumption 2 (the margin) and 3
        p = sc.perturbed(seed).positions
        assert (sc.tube.boundary_distance(p) >= sc.r_s).all()
        assert not cKDTree(p).query_pairs(2 * sc.r_s)


def test_perturbed_gives_up_when_no_jitter_fits(tiny):
    sc = tiny()  # a 6 m x 3 m channel: a jitter of up to 1 km almost never lands inside
    with pytest.raises(ScenarioError, match="no jitter of amplitude 1000.0 m"):
        sc.perturbed(1, amplitude_m=1000.0)


# -- controller parameters ------------------------------------------------------
def test_controller_merges_scenario_params_and_overrides(tiny, register_double):
    name = register_double(Still)
    sc = tiny(params={name: {"k2": 1.0, "k3": 2.0}})
    ctrl = sc.controller(name, k3=5.0, solver="x")
    assert isinstance(ctrl, Still)
    assert ctrl.params == {"k2": 1.0, "k3": 5.0, "solver": "x"}
    assert (ctrl.r_s, ctrl.r_a, ctrl.tube) == (sc.r_s, sc.r_a, sc.tube)
    assert sc.params == {name: {"k2": 1.0, "k3": 2.0}}  # not mutated


# -- presets (need the real tube) ---------------------------------------------
APF = {"apf": {"k2": 1.0, "k3": 1.0, "eps_m": 1e-6, "eps_t": 1e-6, "eps_s": 1e-6}}


def test_paper_sine_preset():
    sc = scenarios.get("paper-sine")
    t = tube.presets.get("paper-sine")
    assert (sc.robots, sc.r_s, sc.r_a, sc.params) == (20, 0.4, 0.8, APF)
    s = np.repeat([1.0, 2.25, 3.5, 4.75], 5)  # back column first (the paper's i = 1..5)
    lam = np.tile([-2.5, -1.25, 0.0, 1.25, 2.5], 4)
    np.testing.assert_array_equal(sc.positions, t.point_at(s, lam))
    assert sc.v_max.tolist() == [3.0] * 5 + [2.3] * 5 + [1.6] * 5 + [0.9] * 5
    f = t.project(sc.positions)
    np.testing.assert_allclose(f.s, s, atol=1e-6)  # METHODS.md 2 projection accuracy
    np.testing.assert_allclose(f.lam, lam, atol=1e-6)


def test_gazebo_and_tello_presets():
    gz = scenarios.get("gazebo-waypoints")
    expected = [(18, 0.5), (18, -0.5), (19, 0.2), (19, -0.8), (20, -0.5), (20, -1.5), (21, -1)]
    assert gz.positions.tolist() == [list(map(float, p)) for p in [*expected, (21, -2)]]
    assert gz.v_max.tolist() == [3.0] * 8 and (gz.r_s, gz.r_a, gz.params) == (0.4, 0.8, APF)
    tl = scenarios.get("tello-lab")
    t = tube.presets.get("tello-lab")
    s, lam = np.repeat([0.5, 1.15], 3), np.tile([-0.65, 0.0, 0.65], 2)
    np.testing.assert_array_equal(tl.positions, t.point_at(s, lam))
    assert tl.v_max.tolist() == [0.5] * 6 and (tl.r_s, tl.r_a, tl.params) == (0.2, 0.4, APF)


def start_stats(sc: scenarios.Scenario, radius: float = 2.0) -> tuple[float, float]:
    """Local density [robots/m^2] within 2.5 m and mean neighbours within ``radius`` [m]."""
    tree = cKDTree(sc.positions)
    local = np.array([len(n) for n in tree.query_ball_point(sc.positions, 2.5)])
    near = np.array([len(n) - 1 for n in tree.query_ball_point(sc.positions, radius)])
    return float(local.mean() / (math.pi * 2.5**2)), float(near.mean())


@pytest.mark.parametrize("m", [10, 100, 1000])
def test_dense_family_keeps_paper_sine_crowding(m):
    sc = scenarios.get("dense", robots=m)
    ref_density, ref_nb = start_stats(scenarios.get("paper-sine"))
    density, nb = start_stats(sc)
    assert sc.robots == m and sc.options == {"robots": m, "density": 1.0}
    assert (sc.r_s, sc.r_a, sc.params) == (0.4, 0.8, APF)
    # Assumptions 2-3 were checked on construction; spacing stays clear of r_a + r_s
    d, _ = cKDTree(sc.positions).query(sc.positions, k=2)
    assert d[:, 1].min() == pytest.approx(1.25, abs=1e-9) and d[:, 1].min() > sc.r_a + sc.r_s
    if m >= 100:  # "close": within 30 % of paper-sine (edge effects dominate at M = 10)
        assert density == pytest.approx(ref_density, rel=0.3)
        assert nb == pytest.approx(ref_nb, rel=0.3)
    assert set(sc.v_max.tolist()) <= {0.9, 1.6, 2.3, 3.0}
    ell = sc.tube.length_to_finish(sc.positions)
    assert sc.tube.length == pytest.approx(ell.max() - ell.min() + 30.0, abs=2e-3)  # x_end in mm


def test_dense_density_parameter():
    base = scenarios.get("dense", robots=200)
    crowded = scenarios.get("dense", robots=200, density=2.0)
    sparse = scenarios.get("dense", robots=200, density=0.5)
    dens = [start_stats(sc)[0] for sc in (sparse, base, crowded)]
    assert dens[0] < dens[1] < dens[2]
    d, _ = cKDTree(crowded.positions).query(crowded.positions, k=2)
    assert d[:, 1].min() == pytest.approx(1.25 / math.sqrt(2.0), abs=1e-9)
    with pytest.raises(ScenarioError, match=r"density 2.5 .*2 r_s = 0.8 m .*density < 2.44"):
        scenarios.get("dense", robots=20, density=2.5)
    for bad in (0, -1, 1.5):
        with pytest.raises(ScenarioError, match="robots must be a positive integer"):
            scenarios.get("dense", robots=bad)


# -- TOML -----------------------------------------------------------------------
def test_example_toml_loads():
    sc = scenarios.get(str(EXAMPLE))
    assert sc.name == "example-s-bend" and sc.robots == 6
    assert sc.params["apf"]["k2"] == 1.0 and sc.t_max == 40.0
    assert scenarios.load(EXAMPLE).positions.tolist() == sc.positions.tolist()


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (("[swarm]", "[swarm]\ncolour = 'red'"), r"unknown key colour; accepted: positions"),
        (("name =", "nam ="), r"unknown key nam"),
        (("r_s = 0.3", "r_s = 0.55"), r"Assumption 3"),
        (("r_a = 0.6", "r_a = 0.3"), r"r_a must exceed r_s"),
    ],
)
def test_bad_toml_is_rejected(tmp_path, edit, match):
    text = EXAMPLE.read_text().replace(*edit, 1)
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError, match=match):
        scenarios.load(path)


def test_missing_toml_file():
    with pytest.raises(ScenarioError, match="cannot read scenario file"):
        scenarios.get("no/such/file.toml")


def test_toml_with_explicit_positions(tmp_path):
    text = EXAMPLE.read_text()
    text = text.replace("s = [1.0, 2.0]", "positions = [[1.0, 0.5], [1.0, -0.5], [2.5, 0.0]]")
    text = re.sub(r"(?m)^lam = .*$", "", text).replace("v_max = [1.2, 0.8]", "v_max = 1.0")
    path = tmp_path / "explicit.toml"
    path.write_text(text)
    sc = scenarios.get(str(path))
    assert sc.positions.tolist() == [[1.0, 0.5], [1.0, -0.5], [2.5, 0.0]]
    assert sc.v_max.tolist() == [1.0, 1.0, 1.0] and sc.options["file"] == str(path)
    path.write_text(text.replace("positions =", "s = [1.0]\npositions =", 1))
    with pytest.raises(ScenarioError, match="not both"):
        scenarios.load(path)
