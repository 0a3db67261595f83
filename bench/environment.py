"""Machine and package fingerprint for reports and the perf check (METHODS.md sections 5 and 7).

``fingerprint()`` records what a timing or safety figure depends on: CPU model (and
its family, model number, clock and threads per core), cores (total and available to
this process), OS, Python, the versions of the numerical and solver packages, the
BLAS/OpenMP thread settings actually in force, the git commit, the host and the date.
``comparable_key()`` keeps the fields that must match for two machines to give
bit-identical closed-loop results (the perf check compares safety metrics exactly only then).
``pin_threads()`` limits BLAS/OpenMP to one thread in a timing process.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import functools
import os
import platform
import socket
import subprocess
from collections.abc import Mapping
from importlib import metadata
from pathlib import Path
from typing import Any

from controllers import solvers as _solvers

# Packages whose version changes QP results bit for bit: every registered solver's but the
# test reference's (cvxpy), and qpsolvers, which calls several of them.
SOLVER_PACKAGES = tuple(
    dict.fromkeys(
        [*(s.package for s in _solvers.REGISTRY.values() if s.name != "cvxpy"), "qpsolvers"]
    )
)
# Distributions whose versions a result depends on (names as pip knows them).
PACKAGES = (
    "numpy",
    "scipy",
    "pandas",
    *SOLVER_PACKAGES,
    "cvxpy",
    "numba",  # the compiled kernels (controllers.compiled)
    "llvmlite",
    "joblib",
    "dask",
    "distributed",
    "threadpoolctl",
)
THREAD_ENV_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
MISSING = "missing"
UNKNOWN = "unknown"

REPO_ROOT = Path(__file__).resolve().parent.parent

_thread_limiter: Any = None  # keeps threadpoolctl's limits alive for the process


def package_versions(names: tuple[str, ...] = PACKAGES) -> dict[str, str]:
    """Installed version of each distribution, ``"missing"`` when it is not installed."""
    out: dict[str, str] = {}
    for name in names:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = MISSING
    return out


def cpu_model() -> str:
    """CPU model name (from /proc/cpuinfo on Linux, else ``platform.processor()``)."""
    try:
        for line in Path("/proc/cpuinfo").read_text(encoding="utf-8").splitlines():
            key, _, value = line.partition(":")
            if key.strip() in ("model name", "Hardware", "Processor") and value.strip():
                return value.strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or UNKNOWN


def cpu_detail(cpuinfo: str | None = None) -> dict[str, Any]:
    """What tells two CPUs of one model name apart (``AMD EPYC`` names several generations,
    their speed a factor of 2 apart on the same 2-core job): family, model, stepping, the
    clock [MHz] and hardware threads per core (2: SMT, two vCPUs sharing one core), from
    /proc/cpuinfo's first processor (``cpuinfo``: its text, for tests); {} where it is
    not there."""
    if cpuinfo is None:
        try:
            cpuinfo = Path("/proc/cpuinfo").read_text(encoding="utf-8")
        except OSError:
            return {}
    fields: dict[str, str] = {}
    for line in cpuinfo.splitlines():
        if not line.strip():
            break  # the first processor's block only
        key, _, value = line.partition(":")
        fields.setdefault(key.strip(), value.strip())
    out: dict[str, Any] = {}
    for key, name in (("cpu family", "family"), ("model", "model"), ("stepping", "stepping")):
        if fields.get(key, "").isdigit():
            out[name] = int(fields[key])
    with contextlib.suppress(KeyError, ValueError):
        out["mhz"] = round(float(fields["cpu MHz"]))
    siblings, cores = fields.get("siblings", ""), fields.get("cpu cores", "")
    if siblings.isdigit() and cores.isdigit() and int(cores) > 0:
        out["threads_per_core"] = int(siblings) // int(cores)
    return out


def cpu_description(env: Mapping[str, Any]) -> str:
    """'AMD EPYC (family 26 model 2, 2.6 GHz, 1 thread per core)': environment.json's CPU
    with its ``cpu_detail`` (the name alone for a file written before it was recorded)."""
    name = str(env.get("cpu") or UNKNOWN)
    detail = env.get("cpu_detail") or {}
    parts = []
    if "family" in detail and "model" in detail:
        parts.append(f"family {detail['family']} model {detail['model']}")
    if "mhz" in detail:
        parts.append(f"{detail['mhz'] / 1000:.1f} GHz")
    if "threads_per_core" in detail:
        n = int(detail["threads_per_core"])
        parts.append(f"{n} thread{'s' if n != 1 else ''} per core")
    return f"{name} ({', '.join(parts)})" if parts else name


def numpy_simd() -> list[str]:
    """numpy's dispatch targets in force (``X86_V3``: AVX2; ``X86_V4``: AVX-512, which the
    bench turns off, METHODS.md 4.6); [] where numpy does not say."""
    try:
        from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__
    except ImportError:
        return []
    return [name for name in __cpu_dispatch__ if __cpu_features__.get(name)]


def memory_settings() -> dict[str, Any]:
    """numpy's huge-page advice for large arrays (``NUMPY_MADVISE_HUGEPAGE``, and whether it
    is in force) and the kernel's transparent huge pages (``enabled``, ``defrag``: the mode
    in brackets; "unknown" off Linux): together they decide whether a large array is backed
    by huge pages, whose first touch was slow and erratic on the CI's machines (METHODS.md 5)."""
    try:
        from numpy._core.multiarray import _get_madvise_hugepage  # type: ignore[attr-defined]

        advice: bool | str = bool(_get_madvise_hugepage())
    except ImportError:
        advice = UNKNOWN
    out: dict[str, Any] = {
        "NUMPY_MADVISE_HUGEPAGE": os.environ.get("NUMPY_MADVISE_HUGEPAGE", "unset"),
        "numpy_hugepage_advice": advice,
    }
    for name in ("enabled", "defrag"):
        try:
            text = Path(f"/sys/kernel/mm/transparent_hugepage/{name}").read_text()
            out[f"thp_{name}"] = (
                text.split("[", 1)[1].split("]", 1)[0] if "[" in text else text.strip()
            )
        except (OSError, IndexError):
            out[f"thp_{name}"] = UNKNOWN
    return out


def cores_available() -> int:
    """Cores this process may run on (CPU affinity), falling back to ``os.cpu_count()``."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def thread_settings() -> dict[str, Any]:
    """BLAS/OpenMP thread environment variables and the thread pools actually loaded.

    Imports numpy and scipy.linalg first so their BLAS libraries are loaded and seen.
    """
    import numpy  # noqa: F401  (loads BLAS)
    import scipy.linalg  # noqa: F401
    from threadpoolctl import threadpool_info

    pools = [
        {
            "user_api": info.get("user_api"),
            "internal_api": info.get("internal_api"),
            "num_threads": info.get("num_threads"),
            "version": info.get("version"),
            "library": Path(str(info.get("filepath", ""))).name,
        }
        for info in threadpool_info()
    ]
    return {
        "env": {var: os.environ.get(var, "unset") for var in THREAD_ENV_VARS},
        "threadpools": pools,
    }


def _git(root: str | Path, *args: str) -> str:
    """The output of a read-only git command in ``root`` (``--no-optional-locks``: it never
    rewrites the index); OSError or SubprocessError when git is missing or fails."""
    return subprocess.run(
        ["git", "--no-optional-locks", "-C", str(root), *args],
        capture_output=True,
        text=True,
        timeout=30,
        check=True,
    ).stdout


def committed_files(folder: Path) -> list[str]:
    """The files of ``folder`` that git tracks (committed), by name; empty outside a git
    work tree or without git. Read-only, like :func:`git_commit`."""
    try:
        listed = _git(folder, "ls-files", "--", ".")
    except (OSError, subprocess.SubprocessError):
        return []
    return [line for line in listed.splitlines() if line.strip()]


@functools.lru_cache(maxsize=1)
def git_commit(root: str = str(REPO_ROOT)) -> str:
    """HEAD commit of the repository holding this file, ``-dirty`` if it has changes.

    Read-only: ``--no-optional-locks`` keeps ``git status`` from rewriting the index.
    Returns ``"unknown"`` outside a git work tree or without git.
    """
    try:
        head = _git(root, "rev-parse", "HEAD").strip()
        status = _git(root, "status", "--porcelain")
    except (OSError, subprocess.SubprocessError):
        return UNKNOWN
    if not head:
        return UNKNOWN
    return head + ("-dirty" if status.strip() else "")


def hostname() -> str:
    return socket.gethostname() or UNKNOWN


def utc_timestamp() -> str:
    """Now, UTC, ISO 8601 to the second (``2025-01-31T12:00:00Z``)."""
    now = _dt.datetime.now(_dt.UTC).replace(microsecond=0)
    return now.isoformat().replace("+00:00", "Z")


def fingerprint() -> dict[str, Any]:
    """Everything a report states about the machine and software (METHODS.md section 5)."""
    uname = platform.uname()
    return {
        "cpu": cpu_model(),
        "cpu_detail": cpu_detail(),
        "cores": os.cpu_count() or 1,
        "cores_available": cores_available(),
        "platform": platform.platform(),
        "system": uname.system,
        "release": uname.release,
        "machine": uname.machine,
        "libc": "".join(platform.libc_ver()) or UNKNOWN,
        "python": platform.python_version(),
        "python_implementation": platform.python_implementation(),
        "packages": package_versions(),
        "threads": thread_settings(),
        "numpy_simd": numpy_simd(),
        "memory": memory_settings(),
        "commit": git_commit(),
        "hostname": hostname(),
        "timestamp": utc_timestamp(),
    }


# fields of a comparable or machine key (``bench.perf.local_baseline``) that older files lack
RECORDED_SINCE = ("numpy_simd", "cpu_kind")


def comparable_key(fp: dict[str, Any]) -> dict[str, str]:
    """Fields that must be equal for exact (1e-9) comparison of seeded safety results.

    The closed loop is chaotic, so any change of floating-point behaviour (platform,
    CPU architecture, Python, numpy, scipy, a QP solver) moves the figures by ~0.01 m.
    ``platform`` here is the OS and C library (``Linux-glibc2.36``), not the full
    ``platform.platform()`` string: a kernel update does not change libm results.
    ``numpy_simd``, numpy's dispatch targets in force, where the fingerprint records them:
    numpy's AVX-512 kernels give other last bits than its AVX2 ones (METHODS.md 4.6).
    """
    packages = fp.get("packages", {})
    key = {
        "platform": f"{fp.get('system', UNKNOWN)}-{fp.get('libc', UNKNOWN)}",
        "machine": str(fp.get("machine", UNKNOWN)),
        "python": str(fp.get("python", UNKNOWN)),
    }
    for name in ("numpy", "scipy", *SOLVER_PACKAGES):
        key[name] = str(packages.get(name, MISSING))
    if "numpy_simd" in fp:
        key["numpy_simd"] = " ".join(fp["numpy_simd"]) or UNKNOWN
    return key


def key_differences(base: Mapping[str, Any], now: Mapping[str, Any]) -> dict[str, tuple[Any, Any]]:
    """The fields of two comparable (or machine) keys that differ: {field: (base, now)}.

    A solver package that ``base`` lacks (absent from it, or MISSING) is left out: the
    controllers take a solver by its name, never by what is installed, so a package the
    base's machine did not have ran in none of its figures, and one installed since (a new
    solver in the registry) cannot move them. So is a field recorded only since the base was
    written (:data:`RECORDED_SINCE`, absent from the base): it is not known there. Every
    other field counts, a solver that ``now`` lacks too."""
    solvers = set(SOLVER_PACKAGES)
    return {
        k: (base.get(k), now.get(k))
        for k in sorted(set(base) | set(now))
        if base.get(k) != now.get(k)
        and not (k in solvers and base.get(k, MISSING) == MISSING)
        and not (k in RECORDED_SINCE and k not in base)
    }


def pin_threads(limit: int = 1) -> None:
    """Limit BLAS/OpenMP pools to ``limit`` threads for the rest of this process.

    ``bench/__init__`` already sets the environment variables before numpy loads;
    this also covers libraries loaded earlier or that ignore them (threadpoolctl).
    """
    global _thread_limiter
    from threadpoolctl import threadpool_limits

    _thread_limiter = threadpool_limits(limits=limit)
