"""Machine and package fingerprint (bench.environment)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from bench import environment


def test_fingerprint_has_what_a_report_states():
    fp = environment.fingerprint()
    fields = "cpu cores cores_available platform system machine python packages threads commit"
    for key in (*fields.split(), "hostname", "timestamp"):
        assert key in fp, key
    assert fp["cores"] >= 1 and 1 <= fp["cores_available"] <= fp["cores"]
    assert set(environment.PACKAGES) <= set(fp["packages"])
    assert fp["packages"]["numpy"] != environment.MISSING
    assert set(fp["threads"]["env"]) == set(environment.THREAD_ENV_VARS)
    assert fp["timestamp"].endswith("Z")
    json.dumps(fp)  # plain JSON


# Two processors of a 2-core machine with SMT (siblings 2, one core): only the first counts.
_CPUINFO = """processor\t: 0
vendor_id\t: AuthenticAMD
cpu family\t: 23
model\t\t: 49
model name\t: AMD EPYC
stepping\t: 0
cpu MHz\t\t: 1999.999
siblings\t: 2
cpu cores\t: 1

processor\t: 1
cpu family\t: 99
cpu MHz\t\t: 3000.0
"""


def test_cpu_detail_tells_two_cpus_of_one_name_apart():
    slow = environment.cpu_detail(_CPUINFO)
    assert slow == {"family": 23, "model": 49, "stepping": 0, "mhz": 2000, "threads_per_core": 2}
    env = {"cpu": "AMD EPYC", "cpu_detail": slow}
    text = "AMD EPYC (family 23 model 49, 2.0 GHz, 2 threads per core)"
    assert environment.cpu_description(env) == text
    fast = {"family": 26, "model": 2, "mhz": 2596, "threads_per_core": 1}
    text = "AMD EPYC (family 26 model 2, 2.6 GHz, 1 thread per core)"
    assert environment.cpu_description({"cpu": "AMD EPYC", "cpu_detail": fast}) == text
    # an environment.json from before the detail was recorded, and a machine without it
    assert environment.cpu_description({"cpu": "AMD EPYC"}) == "AMD EPYC"
    assert environment.cpu_detail("model name\t: Some ARM board\n") == {}
    assert isinstance(environment.fingerprint()["cpu_detail"], dict)


def test_numpy_s_avx512_kernels_are_off():
    """numpy's AVX-512 exp and sin differ in the last bit from the C library's, which the
    compiled kernels call: with them on, the python and compiled paths would part by an ulp
    (and the chaotic closed loop by centimetres). ``make`` and the bench package turn them
    off before numpy loads; a process that imported numpy first keeps them."""
    assert "X86_V4" not in environment.numpy_simd()
    code = "import bench, numpy; from bench import environment as e; print(e.numpy_simd())"
    env = {k: v for k, v in os.environ.items() if k != "NPY_DISABLE_CPU_FEATURES"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert out.returncode == 0 and "X86_V4" not in out.stdout, out.stderr
    assert isinstance(environment.fingerprint()["numpy_simd"], list)


def test_numpy_s_huge_page_advice_is_off() -> None:
    """The bench's processes (bench/__init__, which the tests' conftest imports first) run
    with numpy's huge-page advice off, and environment.json says so with the kernel's
    transparent huge-page modes."""
    memory = environment.fingerprint()["memory"]
    assert memory["NUMPY_MADVISE_HUGEPAGE"] == "0" and memory["numpy_hugepage_advice"] is False
    assert set(memory) == {
        "NUMPY_MADVISE_HUGEPAGE", "numpy_hugepage_advice", "thp_enabled", "thp_defrag"
    }  # fmt: skip
    code = "import bench; from bench import environment as e; print(e.memory_settings())"
    env = {k: v for k, v in os.environ.items() if k != "NUMPY_MADVISE_HUGEPAGE"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert out.returncode == 0 and "'numpy_hugepage_advice': False" in out.stdout, out.stderr


def test_missing_package_and_comparable_key():
    assert environment.package_versions(("no-such-package-xyz",)) == {
        "no-such-package-xyz": environment.MISSING
    }
    fp = environment.fingerprint()
    key = environment.comparable_key(fp)
    versions = {"numpy", "scipy", *environment.SOLVER_PACKAGES}
    assert set(key) == {"platform", "machine", "python", "numpy_simd", *versions}
    assert "X86_V4" not in key["numpy_simd"]  # the bench's processes run without AVX-512
    assert key["numpy"] == fp["packages"]["numpy"]
    other = json.loads(json.dumps(fp))
    other["timestamp"], other["hostname"], other["release"] = "later", "elsewhere", "6.99"
    assert environment.comparable_key(other) == key  # date, host, kernel do not matter
    other["packages"]["osqp"] = "0.0.1"
    assert environment.comparable_key(other) != key
    avx512 = {**fp, "numpy_simd": [*fp["numpy_simd"], "X86_V4"]}  # numpy's AVX-512 on
    assert environment.key_differences(key, environment.comparable_key(avx512)) == {
        "numpy_simd": (key["numpy_simd"], environment.comparable_key(avx512)["numpy_simd"])
    }
    older = {k: v for k, v in fp.items() if k != "numpy_simd"}  # written before it was kept
    assert "numpy_simd" not in environment.comparable_key(older)
    assert environment.key_differences(environment.comparable_key(older), key) == {}


def test_key_differences_leave_out_only_a_solver_the_base_lacked():
    base = environment.comparable_key(environment.fingerprint())
    assert environment.key_differences(base, base) == {}
    solver = environment.SOLVER_PACKAGES[0]
    older = {k: v for k, v in base.items() if k != solver}  # written before it joined
    assert environment.key_differences(older, base) == {}
    assert environment.key_differences({**base, solver: environment.MISSING}, base) == {}
    # the other way round it counts: the base ran with it, this machine lacks it
    assert set(environment.key_differences(base, older)) == {solver}
    assert set(environment.key_differences(base, {**base, solver: "0.0.1"})) == {solver}
    for field in ("numpy", "scipy", "python", "platform"):  # never left out
        assert set(environment.key_differences({**base, field: environment.MISSING}, base)) == {
            field
        }


def test_git_commit_outside_a_work_tree_is_unknown(tmp_path):
    assert environment.git_commit(str(tmp_path)) == environment.UNKNOWN


def _git(repo: Path, *args: str) -> str:
    cmd = ["git", "-C", str(repo), "-c", "user.name=t", "-c", "user.email=t@example.org"]
    cmd += ["-c", "commit.gpgsign=false"]
    return subprocess.run([*cmd, *args], capture_output=True, text=True, check=True).stdout


@pytest.mark.skipif(shutil.which("git") is None, reason="needs git")
def test_git_commit_of_a_work_tree_is_its_head_and_dirty_state(tmp_path):
    repo = tmp_path / "repo"
    repo.mkdir()
    _git(repo, "init", "-q")
    (repo / "a.txt").write_text("a\n")
    _git(repo, "add", "a.txt")
    _git(repo, "commit", "-q", "-m", "a")
    head = _git(repo, "rev-parse", "HEAD").strip()
    assert len(head) == 40
    environment.git_commit.cache_clear()
    assert environment.git_commit(str(repo)) == head
    (repo / "a.txt").write_text("b\n")
    environment.git_commit.cache_clear()  # cached per root for the process
    assert environment.git_commit(str(repo)) == head + "-dirty"
    environment.git_commit.cache_clear()


def test_threads_are_pinned():
    assert "OMP_NUM_THREADS" in os.environ  # bench/__init__ sets 1 unless set before
    environment.pin_threads()
    pools = environment.thread_settings()["threadpools"]
    assert all(p["num_threads"] == 1 for p in pools)
