"""``tubebench validate FILE.toml``: check a scenario without running it."""

from __future__ import annotations

import argparse
from typing import Any

from bench.commands import checks
from bench.commands import common_args as ca
from bench.commands.parsers import name, positive_float, positive_int

HELP = "check a scenario (a TOML file or a preset) without running it"

DESCRIPTION = """\
Build a scenario the way every command does and report what was checked,
without running anything: the file's keys and numbers (unknown or missing
keys, numbers that are not finite), the tube (Assumption 1: no
self-intersection, no crossing of cross sections), the start (Assumption 2:
every robot inside with its safety disc, ahead of the start and behind the
finishing line; Assumption 3: pairs farther apart than 2 r_s), each
[params.CONTROLLER] table (a registered controller that accepts those
parameters and values), and the integration step against r_s.

Exit status: 0 valid; 2 the first problem found, in one line naming the key,
the robot or the parameter.
"""

EPILOG = """\
examples:
  tubebench validate examples/scenario.toml
  tubebench validate dense --robots 500 --density 2
"""


def add_parser(sub: Any) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "validate",
        help=HELP,
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=ca.HelpFormatter,
    )
    p.add_argument(
        "scenario",
        type=name,
        metavar="NAME|FILE.toml",
        help="a scenario TOML file, or a preset (see `tubebench list`)",
    )
    p.add_argument("--robots", type=positive_int, metavar="M", help="swarm size of a preset family")
    p.add_argument(
        "--density",
        type=positive_float,
        metavar="X",
        help="robot density of a preset family, relative to paper-sine",
    )
    ca.add_allow_large_dt(p)
    p.set_defaults(func=run)
    return p


def report(sc: Any) -> list[tuple[str, str]]:
    """What a valid scenario is, as (label, text) rows."""
    import numpy as np

    from bench.sim import metrics
    from bench.tables import settings

    p = sc.positions
    pair = metrics.min_pair_distance(p)
    wall = metrics.min_boundary_distance(sc.tube, p)
    v = sc.v_max
    rows = [
        ("name", f"{sc.name}" + (f": {sc.description}" if sc.description else "")),
        (
            "robots",
            f"{sc.robots}, v_m {v.min():g}-{v.max():g} m/s, r_s {sc.r_s:g} m, r_a {sc.r_a:g} m",
        ),
        ("tube", f"length {sc.tube.length:.4g} m (Assumption 1 holds)"),
        (
            "start",
            f"closest pair {pair:.4g} m (> 2 r_s = {2 * sc.r_s:g} m), closest to a wall "
            f"{wall:.4g} m (> r_s)",
        ),
        (
            "dt, t_max",
            f"{sc.dt:g} s, {sc.t_max:g} s; the fastest robot moves "
            f"{float(np.max(v)) * sc.dt:.3g} m per step (r_s {sc.r_s:g} m)",
        ),
    ]
    for ctrl, params in sc.params.items():
        text = ", ".join(f"{k}={settings.show(val)}" for k, val in params.items())
        rows.append((f"[params.{ctrl}]", text or "(defaults)"))
    rows.append(("content hash", settings.scenario_hash(sc)))
    return rows


def run(args: argparse.Namespace) -> int:
    from bench.sim import scenarios

    options = {
        k: v for k, v in (("robots", args.robots), ("density", args.density)) if v is not None
    }
    from bench.sim import memory

    memory.check(args.scenario, [args.robots] if args.robots else None, [args.density or 1.0])
    sc = scenarios.get(args.scenario, **options)
    for ctrl in sc.params:
        sc.controller(ctrl)  # the values too: a controller checks its parameters when built
    checks.check_step(args, sc)
    rows = report(sc)
    width = max(len(label) for label, _ in rows)
    print(f"{args.scenario}: a valid scenario")
    for label, text in rows:
        print(f"  {label:<{width}}  {text}")
    return 0
