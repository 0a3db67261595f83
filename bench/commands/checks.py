"""Checks of command-line options that need more than parsing, made before any work:
output folders, the Dask scheduler, the integration step (docs/METHODS.md 6.1)."""

from __future__ import annotations

import argparse
import os
import re
import socket
from pathlib import Path
from typing import Any

from bench.commands.parsers import warn
from bench.errors import UsageError


def check_out(path: Path, option: str = "--out", folder: bool = True) -> None:
    """UsageError unless ``path`` is (or can be made) a writable folder, or with ``folder``
    False a writable file; checked before any work, so that no result is lost."""
    kind = "folder" if folder else "file"
    if path.exists() and path.is_dir() != folder:
        actual = "a folder" if path.is_dir() else "a file"
        raise UsageError(f"{option} {path}: is {actual}, not a {kind}")
    parent = path if path.exists() and folder else path.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise UsageError(f"{option} {path}: {parent} is a file, so the {kind} cannot be made")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise UsageError(f"{option} {path}: {parent} is not writable")


_ADDRESS = re.compile(
    r"(?:(?P<scheme>[a-z]+)://)?(?P<host>\[[0-9a-fA-F:]+\]|[^:/\s]+):(?P<port>\d+)"
)


def check_dask(address: str | None, timeout_s: float = 5.0) -> None:
    """UsageError unless ``--dask`` can work: the extra installed, and ``local`` or the
    address of a scheduler that accepts a connection within ``timeout_s``."""
    if not address:
        return
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise UsageError(
            "--dask needs the dask extra: pip install 'tubebench[dask]' (dask, distributed)"
        ) from None
    if address == "local":
        return
    m = _ADDRESS.fullmatch(address)
    if m is None:
        raise UsageError(
            f"--dask {address!r}: expected a scheduler address such as tcp://10.0.0.5:8786, "
            "or 'local'"
        )
    host, port = m["host"].strip("[]"), int(m["port"])
    if (m["scheme"] or "tcp") not in ("tcp", "tls", "ws", "wss"):
        return  # a transport we cannot probe with a socket; the client reports it
    try:
        socket.create_connection((host, port), timeout=timeout_s).close()
    except OSError as exc:
        raise UsageError(
            f"--dask {address}: no scheduler answers at {host}:{port} "
            f"({exc.strerror or type(exc).__name__})"
        ) from None


def check_step(args: argparse.Namespace, sc: Any, dt: float | None = None) -> None:
    """UsageError if the step ``dt`` (None: the scenario's) is too coarse for ``sc``
    (``bench.sim.scenario_checks.step_problem``); with --allow-large-dt a warning instead."""
    from bench.sim.scenario_checks import step_problem

    problem = step_problem(sc, dt)
    if problem is None:
        return
    where = f"scenario {sc.name!r}: " if dt is None else "--dt: "
    if getattr(args, "allow_large_dt", False):
        warn(where + problem)
        return
    raise UsageError(f"{where}{problem}; add --allow-large-dt to run anyway")


def check_sweep(args: argparse.Namespace) -> None:
    """The options of a sweep that can be checked before building its cells."""
    check_out(args.out)
    check_dask(args.dask)


def check_options_apply(
    options: dict[str, tuple[str, Any]], names: list[str], probe: Any, params: Any = None
) -> None:
    """UsageError unless each controller option given means something for the controllers
    run (one rule for ``simulate`` and the sweeps, docs/METHODS.md 6.1).

    options: parameter -> (option as typed, the value(s) given), for the options given;
    names: the controllers run; probe: a scenario to build them on (their ``describe()``
    lists their parameters); params: the ``--param`` settings per controller. ``impl``
    must be an implementation of every controller run (a sweep would otherwise leave
    the cell out); any other option must be a parameter of at least one of them.
    """
    import controllers

    if "impl" in options:
        option, given = options["impl"]
        wanted = given if isinstance(given, list) else [given]
        for name in names:
            have = controllers.get_class(name).impls
            missing = [impl for impl in dict.fromkeys(wanted) if impl not in have]
            if missing:
                raise UsageError(
                    f"{option} {','.join(wanted)}: {name} has no {missing[0]} implementation "
                    f"(it has {', '.join(have)}); leave it out of --controllers, or "
                    f"{missing[0]} out of {option}"
                )
    rest = {key: spec for key, spec in options.items() if key != "impl"}
    if not rest:
        return
    params = params or {}
    described = {
        name: set(probe.controller(name, **dict(params.get(name, {}))).describe()) for name in names
    }
    for key, (option, _) in rest.items():
        if any(key in keys for keys in described.values()):
            continue
        if len(names) == 1:
            raise UsageError(
                f"{option}: {names[0]} has no parameter {key}, so the option would change "
                "nothing; leave it out"
            )
        raise UsageError(
            f"{option}: none of the controllers run ({', '.join(names)}) has the parameter "
            f"{key}, so the option would change nothing; leave it out or add a controller "
            "that has it"
        )


def check_work(
    args: argparse.Namespace, option: str, amount: float, bound: float, what: str, advice: str
) -> None:
    """UsageError before any work, with the estimate, if ``amount`` (of ``what``: runs,
    steps, frames) exceeds ``bound`` and --yes was not given: a mistyped size (``--seeds
    10000000``, ``--dt 1e-9``) is refused rather than started."""
    if amount <= bound or getattr(args, "yes", False):
        return
    raise UsageError(
        f"{option}: about {amount:,.0f} {what}, more than the {bound:,.0f} this command runs "
        f"without asking; {advice}, or add --yes to run them"
    )
