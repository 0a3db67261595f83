"""The acceleration-level CBFs in the safety sweep (METHODS.md 4.8, 9.d): their cells and
how their rows are told apart.

An order-2 run is a CBF controller with ``order=2`` on the ``acceleration`` robot model
(``bench.sim.robots``), in its python implementation (the only one it has; the compiled
loop refuses it). ``safety.csv`` has no ``order`` column: the order is a controller
parameter, recorded in the row's settings (its ``settings`` JSON holds ``describe()``,
whose ``order`` entry is 2 at order 2 and absent at order 1), and :func:`row_orders` reads
it back; a row without settings (a file of schema version 1, a synthetic frame) is order 1.
The robot columns (``robot_model``, ``a_max_mps2``, the sensing noise) keep an order-2
series apart from every velocity-level one in the cell key.
"""

from __future__ import annotations

import json
from collections.abc import Sequence

import pandas as pd

from bench.defaults import ACCEL_MODEL
from bench.safety.cells import SafetyCell, safety_cells
from bench.safety.summary import series_texts
from bench.sim.robots import RobotModel
from bench.tables.schema import NA, SETTINGS_COLUMN

ORDER2 = 2  # the acceleration-level CBF-QP's ``order`` (controllers.cbf_order2)
ORDER2_IMPL = "python"  # its only implementation


def order2_robot(a_max: float, sensing_noise_m: float = 0.0) -> RobotModel:
    """The ``acceleration`` robot with |a| <= ``a_max`` [m/s^2] and shared Gaussian sensing
    noise of ``sensing_noise_m`` [m] (0: exact positions)."""
    return RobotModel(
        sensing_noise_m=float(sensing_noise_m), robot_model=ACCEL_MODEL, a_max_mps2=float(a_max)
    )


def order2_cells(
    *,
    scenarios_: Sequence[tuple[str, float]],
    controllers_: Sequence[str],
    relax: Sequence[str],
    a_max: float,
    seeds: int,
    t_max: float | None = None,
) -> list[SafetyCell]:
    """The order-2 cells: each (scenario, sensing noise sigma [m]) of ``scenarios_`` x
    ``controllers_`` x ``relax`` x seeds 0..N-1, on :func:`order2_robot` (``a_max``), in
    the python implementation (named, so that a plan's ``loop_impl`` leaves it as it is)."""
    cells: list[SafetyCell] = []
    for scen, sigma in scenarios_:
        robot = order2_robot(a_max, sigma)
        for ctrl in controllers_:
            cells += safety_cells(
                scenarios_=[scen],
                controllers_=[ctrl],
                seeds=seeds,
                relax=list(relax),
                impls=[ORDER2_IMPL],
                params={ctrl: {"order": ORDER2}},
                robot=robot,
                t_max=t_max,
            )
    return cells


def _order(text: object) -> int:
    """The ``order`` of one row's settings JSON (1 where it has none)."""
    if not isinstance(text, str) or text == NA:
        return 1
    try:
        settings = json.loads(text)
    except json.JSONDecodeError:
        return 1
    order = settings.get("order", 1) if isinstance(settings, dict) else 1
    return ORDER2 if order == ORDER2 else 1


def row_orders(df: pd.DataFrame) -> pd.Series:
    """The CBF order of each row of a ``safety.csv`` frame (1 or 2), indexed as ``df``: its
    ``cbf_order`` column, else its settings JSON's ``order`` (a frame built without the
    column), else 1."""
    if "cbf_order" in df.columns:
        return pd.to_numeric(df["cbf_order"]).astype(int)
    if SETTINGS_COLUMN not in df.columns:
        return pd.Series(1, index=df.index, dtype=int)
    return pd.Series([_order(t) for t in df[SETTINGS_COLUMN]], index=df.index, dtype=int)


def is_order2(df: pd.DataFrame) -> pd.Series:
    """Which rows of a ``safety.csv`` frame are order-2 runs (boolean, indexed as ``df``)."""
    return row_orders(df) == ORDER2


def series_orders(safety: pd.DataFrame) -> dict[str, int]:
    """Series text (``bench.safety.summary.series_texts``) -> CBF order of its rows, for the
    rows of :func:`bench.safety.summary.summarize_safety`, which carry no settings."""
    orders = row_orders(safety)
    return {t: int(o) for t, o in zip(series_texts(safety), orders, strict=True)}
