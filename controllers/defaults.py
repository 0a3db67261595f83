"""Default controller parameters, in one place (METHODS.md sections 4.1-4.5).

Scenario definitions may override any of these; code paths never hard-code them.
"""

from __future__ import annotations

RELAX_MODES = ("none", "quadratic", "l1")  # CBF slack forms, METHODS.md 4.3
IMPLS = ("python", "compiled")  # implementations; compiled: controllers.compiled (numba)
IMPL = "python"  # the default implementation (METHODS.md 4.6)

# APF, eq. modifiedcontroller with eqs. Vmij and Vti (paper section V-A values).
APF = {
    "k2": 1.0,  # gain of the robot-avoidance barrier V_m,ij [m^3/s]
    "k3": 1.0,  # gain of the tube-keeping barrier V_t,i [m^3/s]
    "eps_m": 1e-6,  # epsilon_m of eq. Vmij [-]
    "eps_t": 1e-6,  # epsilon_t of eq. Vti [-]
    "eps_s": 1e-6,  # epsilon_s of the smooth saturation s(x, eps_s) (eq. sat) [-]
}

# apf-panel, eq. control_highway_dis with eqs. Vli, Vmij, PanelPF, Vtli, Vtri (METHODS.md 4.2).
APF_PANEL = {
    "k1": 1.0,  # gain of the line approaching term of eq. Vli [1/s] (the paper gives none)
    "k2": 1.0,  # gain of the robot-avoidance barrier V_m,ij [m^3/s]
    "k3": 1.0,  # gain of the panel barriers V_tl, V_tr [1/s]
    "eps_m": 1e-6,  # epsilon_m of eq. Vmij [-]
    "eps_s": 1e-6,  # epsilon_s of the smooth saturation (eq. sat) [-]
    "ds": 0.05,  # Riemann spacing of the sums over V_a,i [m]
}

# CBF-QP (Wang, Ames, Egerstedt 2017), METHODS.md 4.3-4.4.
CBF = {
    "gamma_m": 5.0,  # class-K gain of the pair barriers [1/s]
    "gamma_t": 5.0,  # class-K gain of the tube barrier [1/s]
    "speed_sides": 8,  # sides of the speed polygon inscribed in |v| <= v_m
    "w": 1e3,  # quadratic slack weight
    "w1": 1e4,  # linear (exact-penalty) slack weight of relax=l1
    "tol": 1e-6,  # absolute and relative solver tolerance
    "row_check_tol": 1e-5,  # a returned velocity must satisfy its rows to this
    "margin": 0.0,  # robust margin delta: the barriers are built on r_s + delta [m]
}
# recovery_solver re-solves a failed QP with relax=l1 (METHODS.md 4.3). Clarabel for the
# centralized QP: OSQP needs thousands of ADMM iterations on the l1 QP at tol 1e-6
# (w1 = 1e4 dominates its residuals), an interior-point method about 20.
# pairs: which pairs get a row (METHODS.md 4.3): "neighbours" (within the sensing radius),
# "all" (every pair, the paper's CBF), "certified" (every pair that can bind: as "all").
PAIR_FORMS = ("neighbours", "all", "certified")
# decompose: solve the QP as independent QPs over the components of its pair-row graph
# (METHODS.md 4.3, controllers/decompose.py), the same optimum; off by default (turning it
# on changes seeded closed-loop runs at solver round-off and the solve counts).
# dense_max: components of at most this many robots are solved dense by DAQP, the larger
# ones together as one sparse QP with ``solver`` (the cut measured in METHODS.md 4.3).
CBF_CENTRAL = {
    **CBF,
    "relax": "none",
    "solver": "osqp",
    "warm": True,
    "recovery_solver": "clarabel",
    "pairs": "neighbours",
    "decompose": False,
    "dense_max": 48,
}
# hold_s: the command hold the 3-D tube rows guard (METHODS.md 4.7, "The held command"):
# every preset's integration step dt [s]; a run sets it to its own hold unless given.
HOLD_S = 0.01
DENSE_SOLVER = "daqp"  # the solver of decompose's dense components
# A component is *free* when every row holds at x0 = (v_hat, 0) to this [row units]: x0 is
# then its optimum. Far below tol, far above round-off (a speed row at its vertex: ~1e-15).
FREE_TOL = 1e-9
# The acceleration-level CBF-QPs (``order=2``, METHODS.md 4.8) of both CBF controllers:
# h_ddot + k1 h_dot + k0 h >= 0, k1 = alpha_1 + alpha_2, k0 = alpha_1 alpha_2 (here
# alpha_1 = alpha_2 = 2 / s), the nominal a_hat = k_v (v_m t_c - v); a_max [m/s^2] and
# period (the control period T_c [s] the speed rows look ahead over) default to the robot
# model's (``Controller.bind_robot``). Gains chosen in METHODS.md 4.8.
CBF_ORDER2 = {
    "order": 1,  # 1: the velocity-level QPs; 2: the acceleration-level ones
    "k0": 4.0,  # [1/s^2]
    "k1": 4.0,  # [1/s]
    "k_v": 2.0,  # [1/s]
    "v_close": 2.0,  # closing speed the default neighbour radius covers [m/s]
    "split": None,  # cbf-distributed's pair-row shares: half | closing (None: ORDER2_SPLIT)
    "a_max": None,
    "period": None,
}
# order=2's default relax, for both controllers: a slack that acts at every active row (the
# distributed QP's quadratic default) relaxes the second-order condition, and h, integrated
# twice, does not come back (METHODS.md 4.8 measures it). Infeasible solves are recovered by
# relax=l1 and, failing that, braked.
ORDER2_RELAX = "none"
# cbf-distributed's default shares of the order-2 pair rows (controllers/qp_rows2.py): the
# robot that closes in takes the larger share; halves let a robot at its speed limit be
# asked to run away from one closing in from behind (METHODS.md 4.8 measures both).
ORDER2_SPLIT = "closing"
# free_check: a robot whose rows all hold at x0 = (v_hat, 0) to FREE_TOL takes x0, its QP's
# exact optimum, without a solve (METHODS.md 4.4); off by default (turning it on changes
# seeded closed-loop runs at solver round-off and the solve counts).
CBF_DISTRIBUTED = {
    **CBF,
    "relax": "quadratic",
    "solver": "daqp",
    "recovery_solver": "daqp",
    "free_check": False,
}
