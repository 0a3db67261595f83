"""The robot and sensing model options of ``simulate`` and ``safety`` (docs/METHODS.md 3.1):
one option group, and the ``bench.sim.robots.RobotModel`` they give."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import Any

from bench.commands.parsers import (
    noise_model,
    non_negative_float,
    positive_float,
    probability,
    robot_model_name,
)
from bench.defaults import ACCEL_INNER_KV, NOISE_MODELS, ROBOT_MODELS

# Named robot-model options: RobotModel field -> (option, value parser, metavar, help).
ROBOT_OPTIONS: dict[str, tuple[str, Callable[[str], Any], str, str]] = {
    "sensing_noise_m": (
        "--sensing-noise",
        non_negative_float,
        "M",
        "standard deviation sigma of the Gaussian error of perceived positions [m] (default 0)",
    ),
    "noise_model": (
        "--noise-model",
        noise_model,
        "|".join(NOISE_MODELS),
        "shared: one measurement per robot per control step, as motion capture gives; "
        "per-observer: each robot's own error for each robot it sees (default shared)",
    ),
    "latency_s": (
        "--latency",
        non_negative_float,
        "S",
        "age tau_d of the perceived state [s], a multiple of dt (default 0)",
    ),
    "dropout": (
        "--dropout",
        probability,
        "P",
        "probability that a robot misses a neighbour in a control step (default 0)",
    ),
    "control_period_s": (
        "--control-period",
        positive_float,
        "S",
        "controller period T_c [s], a multiple of dt; the command is held between calls "
        "(default dt)",
    ),
    "robot_model": (
        "--robot-model",
        robot_model_name,
        "|".join(ROBOT_MODELS),
        "single: velocity applied at once; first-order: velocity lag of time constant --tau; "
        "double: acceleration clip((v_cmd - v) / tau, --a-max) from rest; acceleration: "
        "acceleration-commanded robots, |a| <= --a-max (order=2 CBFs command a; velocity "
        f"controllers through a = (v_cmd - v) / tau clipped, tau default {1 / ACCEL_INNER_KV:g} s) "
        "(default single)",
    ),
    "tau_s": ("--tau", non_negative_float, "S", "time constant of the lag [s] (default 0)"),
    "a_max_mps2": (
        "--a-max",
        positive_float,
        "M_PER_S2",
        "acceleration limit of --robot-model double or acceleration (which needs it) "
        "[m/s^2] (default none)",
    ),
}


def add_robot_options(p: argparse.ArgumentParser) -> None:
    """The robot and sensing model of a run (every option of ``ROBOT_OPTIONS``), one group."""
    g = p.add_argument_group(
        "robot and sensing model",
        "How the controller perceives the swarm and how the robots follow its commands "
        "(docs/METHODS.md 3.1); the defaults are the ideal robot. Metrics use the true "
        "positions; the noise is seeded by --seed.",
    )
    for key, (option, parse, metavar, text) in ROBOT_OPTIONS.items():
        g.add_argument(option, dest=key, type=parse, metavar=metavar, help=text)


def robot_model(args: argparse.Namespace) -> Any:
    """The ``bench.sim.robots.RobotModel`` of the options given; UsageError naming a bad one."""
    from bench.sim.robots import RobotModel

    given = {key: getattr(args, key) for key in ROBOT_OPTIONS if getattr(args, key) is not None}
    return RobotModel(**given)
