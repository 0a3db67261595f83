"""``tubebench simulate``: one closed-loop run, its metrics, step table and figures."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from bench.errors import UsageError
from controllers.defaults import RELAX_MODES

HELP = "run one controller on one scenario and write its metrics and figures"

DESCRIPTION = """\
Run one controller on one scenario in the closed loop (single integrators,
forward Euler) until every robot has crossed the finishing line, the horizon
is reached, or the swarm stalls. Writes into --out:

  metrics.json           per-run figures: arrivals, min distances, violations,
                         throughput, chatter, solver counts, step-time medians
  steps.csv              one row per step: time_s, active, min_pair_distance_m,
                         min_boundary_distance_m
  figures/distances.png  minimum distances over time with the 2 r_s and r_s limits
  figures/snapshots.png  the swarm in the tube at four times
  trajectory.npz         positions (T+1, M, 2) [m], with --save-trajectory
"""

EPILOG = """\
examples:
  tubebench simulate --scenario paper-sine --controller apf
  tubebench simulate --scenario tello-lab --controller cbf-central --solver clarabel --relax l1
  tubebench simulate --scenario examples/scenario.toml --controller apf --seed 3
  tubebench simulate --scenario dense --robots 200 --controller apf --t-max 20
  tubebench simulate --scenario paper-sine --controller apf --param k2=2 --param k3=0.5
"""

# Named controller options -> controller parameter; passed only when given.
NAMED_PARAMS = {
    "solver": "solver",
    "relax": "relax",
    "gamma_m": "gamma_m",
    "gamma_t": "gamma_t",
    "cbf_sense": "cbf_sense",
}


def parse_value(text: str) -> Any:
    """A --param value: an int, a float, true/false, or else the string itself."""
    lowered = text.strip().lower()
    if lowered in ("true", "false"):
        return lowered == "true"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def parse_params(items: list[str]) -> dict[str, Any]:
    """``["k2=1.5", "solver=osqp"]`` -> ``{"k2": 1.5, "solver": "osqp"}``."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise UsageError(f"--param expects KEY=VALUE, got {item!r}")
        out[key.strip()] = parse_value(value)
    return out


def add_parser(sub: Any) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "simulate",
        help=HELP,
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--scenario",
        required=True,
        metavar="NAME|FILE.toml",
        help="a preset (see `tubebench list`) or a scenario TOML file",
    )
    p.add_argument(
        "--controller", required=True, metavar="NAME", help="controller name (see `tubebench list`)"
    )
    p.add_argument("--robots", type=int, metavar="M", help="swarm size of the dense scenario")
    p.add_argument(
        "--density",
        type=float,
        metavar="X",
        help="robots per square metre relative to paper-sine (dense only)",
    )
    p.add_argument("--dt", type=float, metavar="S", help="integration step [s] (default 0.01)")
    p.add_argument("--t-max", type=float, metavar="S", help="horizon [s] (default 120)")
    p.add_argument(
        "--seed",
        type=int,
        metavar="N",
        help="jitter the start positions by up to 5 cm with this seed",
    )
    p.add_argument(
        "--out",
        type=Path,
        metavar="DIR",
        help="output folder (default results/sim/<scenario>-<controller>)",
    )
    p.add_argument(
        "--save-trajectory",
        action="store_true",
        help="also write trajectory.npz (times_s, positions, arrival_s, v_max)",
    )
    p.add_argument("--no-figures", action="store_true", help="skip the two PNG figures")
    p.add_argument("--progress", action="store_true", help="show a progress bar")
    g = p.add_argument_group("controller parameters (passed only when given)")
    g.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="any controller parameter, e.g. k2=2 or warm=false; repeatable",
    )
    g.add_argument("--solver", help="QP solver of the CBF controllers (osqp, daqp, clarabel, ...)")
    g.add_argument("--relax", choices=RELAX_MODES, help="CBF relaxation")
    g.add_argument("--gamma-m", type=float, help="class-K gain of the pair barriers [1/s]")
    g.add_argument("--gamma-t", type=float, help="class-K gain of the tube barrier [1/s]")
    g.add_argument(
        "--cbf-sense",
        type=float,
        metavar="R",
        help="neighbour radius of the CBF rows [m] (default r_a + r_s)",
    )
    p.set_defaults(func=run)
    return p


def controller_params(args: argparse.Namespace) -> dict[str, Any]:
    """--param entries, then the named options that were given (named ones win)."""
    params = parse_params(args.param)
    for attr, key in NAMED_PARAMS.items():
        value = getattr(args, attr, None)
        if value is not None:
            params[key] = value
    return params


def run(args: argparse.Namespace) -> int:
    from bench import io, runner, scenarios
    from bench.report import sim_figures

    options = {
        k: v for k, v in (("robots", args.robots), ("density", args.density)) if v is not None
    }
    sc = scenarios.get(args.scenario, **options)
    if args.seed is not None:
        sc = sc.perturbed(args.seed)
    ctrl = sc.controller(args.controller, **controller_params(args))
    out = args.out or Path("results") / "sim" / f"{sc.name}-{args.controller}"
    figures = not args.no_figures
    try:
        res = runner.run(
            sc,
            ctrl,
            dt=args.dt,
            t_max=args.t_max,
            progress=args.progress,
            record_trajectory=figures or args.save_trajectory,
        )
    except runner.VelocityBoundError as exc:
        print(f"tubebench: controller error: {exc}", file=sys.stderr)
        return 1
    io.write_json(out / "metrics.json", res.metrics)
    io.write_csv(out / "steps.csv", res.steps)
    if args.save_trajectory and res.trajectory is not None:
        io.write_npz(
            out / "trajectory.npz",
            times_s=res.times_s,
            positions=res.trajectory,
            arrival_s=res.arrival_s,
            v_max=sc.v_max,
        )
    if figures:
        sim_figures.save_figures(res, sc, out / "figures")
    print(summary(res.metrics))
    print(f"wrote {out}/")
    return 0


def summary(m: dict[str, Any]) -> str:
    """A short two-column table of the main figures of a run."""

    def num(key: str, fmt: str = ".3f") -> str:
        value = m.get(key)
        return "-" if value is None or value != value else format(value, fmt)

    status = "stalled" if m["stalled"] else "timeout" if m["timeout"] else "all arrived"
    rows = [
        ("scenario / controller", f"{m['scenario']} / {m['controller']}"),
        ("arrived", f"{m['arrived']} of {m['robots']} ({status})"),
        ("last arrival [s]", num("last_arrival_s", ".2f")),
        (
            "min pair distance [m]",
            f"{num('min_pair_distance_m', '.4f')}  (2 r_s = {2 * m['r_s_m']:g})",
        ),
        (
            "min boundary distance [m]",
            f"{num('min_boundary_distance_m', '.4f')}  (r_s = {m['r_s_m']:g})",
        ),
        (
            "violation steps",
            f"{m['violation_steps']} (deepest {num('max_penetration_m', '.4f')} m)",
        ),
        ("throughput [robots/s]", num("throughput_robots_per_s")),
        ("chatter [m/s]", num("chatter_mps", ".4f")),
        ("controller call, median [us]", num("call_median_us", ".1f")),
        ("steps / wall time [s]", f"{m['steps']} / {num('wall_s', '.2f')}"),
    ]
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)
