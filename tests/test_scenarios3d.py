"""Three-dimensional scenarios (bench.sim.scenarios3d, METHODS.md 2.10)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.spatial.distance import pdist

from bench.sim import scenarios, scenarios3d
from bench.sim.scenario import Scenario
from bench.sim.scenario_checks import ScenarioError
from tube import Tube3D, TubeError, presets3d


def test_helix_3d_is_the_specified_one() -> None:
    sc = scenarios.get("helix-3d")
    assert sc.positions.shape == (20, 3) and sc.robots == 20
    assert (sc.r_s, sc.r_a) == (0.4, 0.8)
    assert sc.tube is presets3d.get("helix-3d")
    assert sc.tube.length == pytest.approx(2.0 * math.pi * math.sqrt(26.0), abs=1e-9)
    # speeds by column of 5, fastest at the back, paper-sine's four
    assert sc.v_max.tolist() == [3.0] * 5 + [2.3] * 5 + [1.6] * 5 + [0.9] * 5
    f = sc.tube.project(sc.positions)
    assert np.allclose(f.s, np.repeat([1.0, 2.25, 3.5, 4.75], 5), atol=1e-9)  # packed start
    assert np.allclose(f.rho, 1.1, atol=1e-9)
    assert pdist(sc.positions).min() > sc.r_a + sc.r_s  # off the sensing radius
    assert sc.tube.boundary_distance(sc.positions).min() == pytest.approx(0.5, abs=1e-9)
    assert sc.params["apf"] == scenarios.PAPER_APF


def test_window_3d() -> None:
    sc = scenarios.get("window-3d")
    assert sc.positions.shape == (20, 3)
    assert sc.tube is presets3d.get("window-3d")
    assert sc.tube.boundary_distance(sc.positions).min() > 0.85


def test_names() -> None:
    assert scenarios.names3d() == ["helix-3d", "window-3d", "dense-3d"]
    assert not set(scenarios.names3d()) & set(scenarios.names())
    with pytest.raises(ScenarioError, match=r"known: paper-sine, .*helix-3d, window-3d, dense-3d"):
        scenarios.get("helix")


@pytest.mark.parametrize(("robots", "density"), [(20, 1.0), (100, 1.0), (100, 0.3), (57, 2.0)])
def test_dense_3d_lattice(robots: int, density: float) -> None:
    sc = scenarios.get("dense-3d", robots=robots, density=density)
    layout = scenarios3d.dense_layout_3d(robots, density)
    assert sc.robots == robots and sc.positions.shape == (robots, 3)
    assert layout.a == pytest.approx(1.25 / density ** (1 / 3))
    assert pdist(sc.positions).min() >= layout.a  # every pair at least the spacing apart
    assert sc.tube.boundary_distance(sc.positions).min() >= 0.5 - 1e-9
    assert sc.tube.length == pytest.approx((layout.cols - 1) * layout.ds + 30.0, abs=1e-6)
    assert set(sc.v_max.tolist()) <= set(scenarios.PAPER_SPEEDS)
    assert sc.v_max[-1] == 0.9  # the front column is the slowest


def test_dense_3d_density_is_robots_per_cubic_metre() -> None:
    """At a fixed M the lattice's robots per m^3 (robots over the swept tube volume of the
    lattice) scale with density, within the rounding of robots per ring."""
    per_m3 = []
    for density in (0.5, 1.0, 2.0):
        lay = scenarios3d.dense_layout_3d(1000, density)
        volume = math.pi * presets3d.HELIX_RADIUS**2 * lay.cols * lay.ds
        per_m3.append(1000 / volume)
    assert per_m3[1] / per_m3[0] == pytest.approx(2.0, rel=0.35)
    assert per_m3[2] / per_m3[1] == pytest.approx(2.0, rel=0.35)


def test_dense_3d_rejects_impossible_densities() -> None:
    with pytest.raises(ScenarioError, match=r"dense-3d: density 4 gives a spacing of 0\.7875 m"):
        scenarios.get("dense-3d", density=4)
    with pytest.raises(ScenarioError, match="robots must be a positive integer"):
        scenarios.get("dense-3d", robots=0)


def test_3d_start_checks_name_robots_in_three_coordinates() -> None:
    sc = scenarios.get("helix-3d")
    with pytest.raises(ScenarioError, match=r"shape \(M, 3\) for a three-dimensional tube"):
        Scenario("x", sc.tube, sc.positions[:, :2], sc.v_max, r_s=0.4, r_a=0.8)
    p = sc.positions.copy()
    p[3] = sc.tube.point_at([2.0], [[1.5, 0.0]])[0]  # 0.1 m from the wall
    with pytest.raises(ScenarioError, match=r"robot 3 at \([-\d.]+, [-\d.]+, [-\d.]+\)"):
        Scenario("x", sc.tube, p, sc.v_max, r_s=0.4, r_a=0.8)
    p = sc.positions.copy()
    p[7] = p[2] + [0.3, 0.0, 0.0]
    with pytest.raises(ScenarioError, match=r"robots 2 and 7 at 0\.3 m"):
        Scenario("x", sc.tube, p, sc.v_max, r_s=0.4, r_a=0.8)


def test_3d_perturbation_is_a_ball() -> None:
    sc = scenarios.get("helix-3d")
    assert sc.perturbed(0) is sc
    jittered = sc.perturbed(3)
    step = np.linalg.norm(jittered.positions - sc.positions, axis=1)
    assert step.min() > 0 and step.max() <= 0.05
    assert np.abs(jittered.positions - sc.positions)[:, 2].max() > 0.005  # z moves too
    assert np.array_equal(jittered.positions, sc.perturbed(3).positions)


# -- TOML with three-component points ---------------------------------------------------
EXAMPLE_3D = Path(__file__).resolve().parents[1] / "examples" / "scenario3d.toml"


def test_example_3d_toml_loads() -> None:
    sc = scenarios.get(str(EXAMPLE_3D))
    assert isinstance(sc.tube, Tube3D) and sc.name == "example-climb-3d"
    assert sc.positions.shape == (10, 3) and sc.v_max.tolist() == [2.0] * 5 + [1.2] * 5
    f = sc.tube.project(sc.positions)
    np.testing.assert_allclose(f.s, np.repeat([1.0, 2.4], 5), atol=1e-9)
    np.testing.assert_allclose(f.rho, 1.0, atol=1e-9)
    r = sc.tube.width.section(np.array([0.0, sc.tube.length / 2, sc.tube.length]))[1]
    np.testing.assert_allclose(r, [1.8, 1.5, 1.8], atol=1e-12)  # radius sampled over [0, L]


def test_toml_3d_tube_in_closed_form(tmp_path: Path) -> None:
    """A straight tube along x of radius 1: d_t = 1 - sqrt(y^2 + z^2), l(p) = x - L."""
    path = tmp_path / "straight.toml"
    path.write_text(
        "[tube]\nwaypoints = [[0, 0, 0], [10, 0, 0]]\nradius = 1.0\n"
        "[swarm]\nr_s = 0.3\nr_a = 0.6\nv_max = 1.0\n"
        "positions = [[1, 0.3, 0.4], [2, -0.2, 0.0], [3, 0.0, 0.0]]\n"
    )
    sc = scenarios.load(path)
    assert sc.tube.dim == 3 and sc.positions.shape == (3, 3)
    p = sc.positions
    np.testing.assert_allclose(sc.tube.d_t(p), [0.5, 0.8, 1.0], atol=1e-9)
    np.testing.assert_allclose(sc.tube.length_to_finish(p), p[:, 0] - 10.0, atol=1e-9)
    sc.controller("cbf-central")  # the 3-D controllers build on it


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (("radius = [1.8, 1.5, 1.8]", "half_width = 1.8"), r"half_width is a plane tube's width"),
        (("radius = [1.8, 1.5, 1.8]", ""), r"missing the radius"),
        (("[20.0, 0.0, 4.0]", "[20.0, 0.0]"), r"give every point as \[x, y\]"),
        (("rho = 1.0", "lam = [0.0, 1.0]"), r"lam: the plane lattice's row offsets"),
        (("count = 5", "count = 2.5"), r"count: expected a whole number"),
        (("rho = 1.0", "rho = 1.0\npositions = [[1, 0, 0]]"), r"positions or rings"),
        (("rho = 1.0", "# no rho"), r"or rings: s, rho and count"),
        (("radius = [1.8, 1.5, 1.8]", "radius = [1.8, 1.5]\ns = [0.0, 3.0]"), r"s must end"),
    ],
)
def test_bad_3d_toml_is_rejected(tmp_path: Path, edit: tuple[str, str], match: str) -> None:
    text = EXAMPLE_3D.read_text()
    assert edit[0] in text
    path = tmp_path / "bad.toml"
    path.write_text(text.replace(*edit, 1))
    with pytest.raises((ScenarioError, TubeError), match=match) as info:
        scenarios.load(path)
    assert "\n" not in str(info.value)


def test_plane_toml_refuses_the_3d_keys(tmp_path: Path) -> None:
    plane = Path(__file__).resolve().parents[1] / "examples" / "scenario.toml"
    path = tmp_path / "bad.toml"
    for edit, match in [
        (
            ("lam = [-0.9, 0.0, 0.9]", "lam = [-0.9, 0.0, 0.9]\nrho = 1.0"),
            r"rho: a key of the rings",
        ),
        (
            ("lam_min = [-2.0, -1.6, -2.0]", "radius = 2.0\nlam_min = [-2.0, -1.6, -2.0]"),
            r"radius applies",
        ),
    ]:
        path.write_text(plane.read_text().replace(*edit, 1))
        with pytest.raises((ScenarioError, TubeError), match=match):
            scenarios.load(path)


def test_validate_and_simulate_a_3d_toml(tmp_path: Path, capsys: Any) -> None:
    from bench import cli

    assert cli.main(["validate", str(EXAMPLE_3D)]) == 0
    assert "a valid scenario" in capsys.readouterr().out
    out = tmp_path / "run"
    args = ["simulate", "--scenario", str(EXAMPLE_3D), "--controller", "cbf-distributed"]
    assert cli.main([*args, "--t-max", "0.3", "--no-figures", "--out", str(out)]) == 0
    assert (out / "metrics.json").exists()


def test_a_3d_toml_is_known_as_3d_without_being_built(tmp_path: Path) -> None:
    """Sweeps route and cost a scenario by its dimension before building it: a TOML file
    with three-component points is three-dimensional as the presets are (its runs cost a
    3-D run's in the robustness order), one with two components plane, and an unreadable
    one plane too (building it then reports what is wrong)."""
    from bench.robustness.plan import RobustnessCell, _cost

    plane = Path(__file__).resolve().parents[1] / "examples" / "scenario.toml"
    assert scenarios.is_3d(str(EXAMPLE_3D)) and scenarios.is_3d("helix-3d")
    assert not scenarios.is_3d(str(plane)) and not scenarios.is_3d("tello-lab")
    broken = tmp_path / "broken.toml"
    broken.write_text("[tube\n", encoding="utf-8")
    assert not scenarios.is_3d(str(broken)) and not scenarios.is_3d(str(tmp_path / "none.toml"))
    cost = {
        name: _cost(RobustnessCell(scenario=name, controller="apf", seed=0))
        for name in (str(EXAMPLE_3D), "helix-3d", str(plane), "tello-lab")
    }
    assert cost[str(EXAMPLE_3D)] == cost["helix-3d"] > cost[str(plane)] == cost["tello-lab"]
