"""controllers registry: built-in names, unknown names, entry points, register()."""

from __future__ import annotations

from importlib.metadata import EntryPoint, EntryPoints

import numpy as np
import pytest
from doubles import DOUBLES, Still

import controllers
from controllers.apf import APF
from tube import presets


class NotAController:
    def __init__(self, **kwargs):
        pass


@pytest.fixture
def make(straight_tube):
    """Controller ``name`` on the straight-channel double of ``conftest``."""

    def build(name, **params):
        return controllers.create(name, tube=straight_tube, r_s=0.4, r_a=0.8, **params)

    return build


@pytest.fixture
def fake_entry_points(monkeypatch):
    """Install entry points of the ``tubebench.controllers`` group, as a package would."""

    def install(**named):
        eps = EntryPoints(
            EntryPoint(name, value, controllers.ENTRY_POINT_GROUP) for name, value in named.items()
        )

        def entry_points(group=None):
            return eps.select(group=group) if group else eps

        monkeypatch.setattr(controllers, "entry_points", entry_points)
        controllers._entry_points.cache_clear()

    yield install
    controllers._entry_points.cache_clear()


def test_builtins_listed(make):
    names = controllers.available()
    assert {"apf", "cbf-central", "cbf-distributed"} <= set(names)
    assert names == sorted(names)
    assert isinstance(make("apf"), APF)
    assert controllers.get_class("apf") is APF


def test_unknown_name_lists_known_ones(make):
    with pytest.raises(controllers.ControllerError) as err:
        make("nope")
    msg = str(err.value)
    assert "'nope'" in msg
    for name in ("apf", "cbf-central", "cbf-distributed"):
        assert name in msg


def test_entry_point_controller_listed_and_created(fake_entry_points, make):
    fake_entry_points(**{"ext-still": "doubles:Still", "ext-apf": "controllers.apf:APF"})
    assert {"ext-still", "ext-apf", "apf"} <= set(controllers.available())
    ctrl = make("ext-still")
    assert type(ctrl) is Still
    np.testing.assert_array_equal(ctrl.velocities(np.ones((3, 2)), 1.0), np.zeros((3, 2)))
    assert isinstance(make("ext-apf", k2=2.0), APF)


def test_broken_entry_point_errors_clearly(fake_entry_points, make):
    fake_entry_points(
        **{"ghost": "no_such_module_xyz:Thing", "plain": f"{__name__}:NotAController"}
    )
    with pytest.raises(controllers.ControllerError, match="'ghost'.*cannot be loaded"):
        make("ghost")
    with pytest.raises(controllers.ControllerError, match="'plain'.*not a Controller subclass"):
        make("plain")


def test_register_and_unregister(make):
    controllers.register("reg-still", Still)
    try:
        assert "reg-still" in controllers.available()
        assert isinstance(make("reg-still"), Still)
    finally:
        controllers.unregister("reg-still")
    assert "reg-still" not in controllers.available()


def test_registered_non_controller_errors(make):
    controllers.register("bad", NotAController)  # type: ignore[arg-type]
    try:
        with pytest.raises(controllers.ControllerError, match="'bad'.*not a Controller subclass"):
            make("bad")
    finally:
        controllers.unregister("bad")


def test_ids_of_the_distributed_call_are_optional_for_every_controller(straight_tube):
    """controllers.base: ``index``/``neighbour_indices`` reach only ``_velocity_one_ids``."""

    class OneByOne(Still):
        modes = (controllers.DISTRIBUTED,)

        def _velocity_one(self, position, v_max, neighbour_positions):
            return np.array([v_max, float(len(neighbour_positions))])

    ctrl = OneByOne(tube=straight_tube, r_s=0.4, r_a=0.8)
    nb = np.zeros((2, 2))
    plain = ctrl.velocity_one(np.zeros(2), 1.5, nb)
    with_ids = ctrl.velocity_one(np.zeros(2), 1.5, nb, index=3, neighbour_indices=np.array([1, 4]))
    np.testing.assert_array_equal(plain, [1.5, 2.0])
    np.testing.assert_array_equal(with_ids, plain)


def test_tubes_and_test_doubles_are_tube_like(straight_tube):
    """What controllers need of a tube (``controllers.TubeLike``): the real one and the double."""
    assert isinstance(presets.get("tello-lab"), controllers.TubeLike)
    assert isinstance(straight_tube, controllers.TubeLike)
    assert not isinstance(object(), controllers.TubeLike)


@pytest.mark.parametrize("cls", DOUBLES, ids=lambda c: c.name)
def test_controller_doubles_keep_the_contract(cls, straight_tube, register_double):
    """Every shared double (tests/doubles.py) is a controller the registry builds by name, and
    each of its calls gives finite velocities within v_m,i, of the contract's shapes."""
    ctrl = controllers.create(register_double(cls), tube=straight_tube, r_s=0.2, r_a=0.4)
    assert type(ctrl) is cls and ctrl.modes
    p = np.array([[1.0, -0.5], [1.0, 0.5], [2.0, 0.0]])
    v_max = np.array([1.0, 0.5, 2.0])
    checks = [ctrl.velocities(p, v_max)]  # every controller's all-robots call
    if controllers.DISTRIBUTED in ctrl.modes:
        checks.append(np.array([ctrl.velocity_one(p[i], v_max[i], p[:0]) for i in range(3)]))
    for v in checks:
        assert v.shape == (3, 2) and np.isfinite(v).all()
        assert (np.hypot(*v.T) <= v_max * (1 + 1e-9)).all()
        assert isinstance(ctrl.last, controllers.CallInfo)
