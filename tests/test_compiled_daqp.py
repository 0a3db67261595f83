"""The DAQP 0.11 struct layouts of controllers.compiled.native: known QPs solved both ways.

The compiled call (``cbf_kernel.solve``: DAQPProblem and DAQPResult written as words,
``daqp_quadprog`` called through its address) must return exactly what ``daqp.solve``
returns on the same arrays: x, the exit flag and the iteration count.
"""

from __future__ import annotations

from typing import Any

import daqp
import numpy as np
import pytest
from numba import njit

from controllers.compiled import cbf_kernel
from controllers.compiled.native import DAQP, DAQP_VERSION

TOL = 1e-6


@njit(cache=True)
def _solve(C: Any, L: Any, W: Any, I: Any, sense: Any, n: int, m: int) -> Any:
    return cbf_kernel.solve(C, L, W, I, sense, n, m)


def _params(daqp_c: DAQP, row_check_tol: float = 1e300) -> cbf_kernel.CBFParams:
    return cbf_kernel.CBFParams(
        r_s=0.0, r_s_prime=0.0, r_a=0.0, half_gamma_m=0.0, gamma_t=0.0, sides=3,
        bound_factor=0.5, relax=0, w=1.0, w1=0.0, row_check_tol=row_check_tol,
        quadprog=daqp_c.quadprog, settings=int(daqp_c.settings.ctypes.data),
    )  # fmt: skip


def compiled_solve(H: np.ndarray, f: np.ndarray, A: np.ndarray, b: np.ndarray) -> Any:
    """x, ok, iterations of the compiled call (no row check: row_check_tol = 1e300)."""
    daqp_c = DAQP.load(TOL)
    m, n = A.shape
    L = cbf_kernel.layout(m)
    W = np.zeros(L.size)
    W[L.G : L.G + m * n] = A.ravel()
    W[L.h : L.h + m] = b
    W[L.lower : L.lower + m] = cbf_kernel.LOWER
    W[L.H : L.H + n * n] = H.ravel()
    W[L.f : L.f + n] = f
    I = np.zeros(18, dtype=np.int64)
    ok, iterations, solve_ns, flag = _solve(_params(daqp_c), L, W, I, np.zeros(m, np.int32), n, m)
    return W[L.x : L.x + n].copy(), flag, iterations, solve_ns


def python_solve(H: np.ndarray, f: np.ndarray, A: np.ndarray, b: np.ndarray) -> Any:
    m = len(b)
    lower, sense = np.full(m, cbf_kernel.LOWER), np.zeros(m, dtype=np.intc)
    x, _, flag, info = daqp.solve(H, f, A, b, lower, sense, primal_tol=TOL)
    return x, flag, info["iterations"]


def test_daqp_is_the_pinned_version() -> None:
    assert daqp.__name__ == "daqp"
    from importlib.metadata import version

    assert version("daqp").startswith(DAQP_VERSION + ".")


def test_closed_form_projection() -> None:
    """min |x - a|^2 s.t. x_1 <= 0, x_1 + x_2 <= 1: x = (0, 1) for a = (2, 3)."""
    H, f = 2.0 * np.eye(2), -2.0 * np.array([2.0, 3.0])
    A, b = np.array([[1.0, 0.0], [1.0, 1.0]]), np.array([0.0, 1.0])
    x, flag, iterations, solve_ns = compiled_solve(H, f, A, b)
    np.testing.assert_allclose(x, [0.0, 1.0], atol=1e-12)
    assert flag == 1 and iterations >= 1 and solve_ns >= 0
    px, pflag, pit = python_solve(H, f, A, b)
    np.testing.assert_array_equal(x, px)
    assert (flag, iterations) == (pflag, pit)


def test_infeasible_flag_matches() -> None:
    H, f = 2.0 * np.eye(2), np.zeros(2)
    A, b = np.array([[1.0, 0.0], [-1.0, 0.0]]), np.array([-1.0, -1.0])  # x_1 <= -1, x_1 >= 1
    x, flag, *_ = compiled_solve(H, f, A, b)
    assert flag < 0 and flag == python_solve(H, f, A, b)[1]


@pytest.mark.parametrize("n", [2, 3])
def test_random_qps_bit_for_bit(n: int) -> None:
    rng = np.random.default_rng(n)
    for _ in range(300):
        m = int(rng.integers(3, 20))
        H = np.diag(rng.uniform(0.5, 3.0, n) if n == 2 else [2.0, 2.0, 2e3])
        f, A, b = rng.normal(size=n), rng.normal(size=(m, n)), rng.normal(size=m) + 0.5
        x, flag, iterations, _ = compiled_solve(H, f, A, b)
        px, pflag, pit = python_solve(H, f, A, b)
        assert (flag, iterations) == (pflag, pit)
        if flag > 0:
            np.testing.assert_array_equal(x, px)
