"""Defaults of the harness, in one place (controller parameters: ``controllers.defaults``).

Commands, sweeps, the main job and the report read these names; none repeats the values.
"""

from __future__ import annotations

from pathlib import Path

# The built-in controllers, in the order tables and figures list them: the default set of
# every sweep (a controller registered by a plug-in joins through --controllers).
CONTROLLERS = ("apf", "cbf-central", "cbf-distributed")
QP_CONTROLLERS = ("cbf-central", "cbf-distributed")

SIM_SCENARIO = "paper-sine"  # the scenario of the report's simulation figures
# The paper's two APF forms, compared on the safety scenarios (METHODS.md 4.2), and the
# controllers of the simulation figures and of the side-by-side animation.
APF_FORMS = ("apf", "apf-panel")
# apf-panel's grid over the choices the paper leaves open (METHODS.md 4.2): caps on a node's
# panel back extent [m] (1, 2, 4, 8 x (r_a + r_s) on paper-sine) and panel gains k3 [1/s]
PANEL_BACK_CAPS = (1.2, 2.4, 4.8, 9.6)
PANEL_GAINS = (0.1, 1.0, 10.0)
FIGURE_CONTROLLERS = (*CONTROLLERS, "apf-panel")
ANIMATION = "animation.mp4"  # under figures/; .gif beside it when no H.264 encoder is found
SCALING_SCENARIO = "dense"  # the scaling family (any M and density): what timing sweeps run
# The three-dimensional set of the bench (METHODS.md 5, "Three-dimensional tubes"): the 3-D
# scaling family and the safety scenario of multicopter swarms.
SCALING_SCENARIO_3D = "dense-3d"
SAFETY_SCENARIOS_3D = ("helix-3d",)
SAFETY_SCENARIOS = ("paper-sine", "gazebo-waypoints", "tello-lab")  # the paper's three
SAFETY_SEEDS = 10  # seeds 0..N-1 of each safety cell
# Where the hard CBF-QP could contradict (claim (d), METHODS.md 9): dense's density limit, a
# tube narrowing to single file; the safety sweep runs the QP controllers there with relax=none.
STRESS_SCENARIOS = ("crowd", "squeeze")
TIMING_ROBOTS = (5, 10, 20, 50, 100, 200, 500, 1000)  # swarm sizes of a timing sweep

OUT = Path("results/latest")  # where commands write when --out is not given
SIM_OUT = Path("results/sim")  # tubebench simulate: SIM_OUT/<scenario>-<controller>
REFERENCE = Path("results/reference")  # the committed copy of a bench run's report
PERF_BASELINE = Path("results/baseline/perf.json")  # the committed perf-check baseline
# tubebench compare (METHODS.md 6.2): a timing row changed when the interval of its B / A
# lies wholly outside (1 / COMPARE_FACTOR, COMPARE_FACTOR); its page is COMPARE_PAGE
# (A and B the two folders' names) beside B unless --html says where.
COMPARE_FACTOR = 1.25
COMPARE_PAGE = "compare-{a}-vs-{b}.html"

# Timing protocol (docs/METHODS.md section 5).
REFERENCE_CONTROLLER = "apf"  # the reference run whose states everyone is timed on
# The state families of a bench: every controller is timed on the states of each of these
# controllers' own closed loops (the APF's wide margins; cbf-central riding its limits).
STATE_FAMILIES = (REFERENCE_CONTROLLER, "cbf-central")
STATES = 40  # recorded states per swarm, evenly spaced over the reference run
WARMUP = 2  # untimed warm-up states before each timed pass
# Above this M a distributed replay times this many robots of each state, a seeded draw
# that is the same for every controller and impl (METHODS.md 5, "Robot sample"): 8,000
# calls of K = 40 states (2,000 at the largest swarms' K = 10) for the median and p95,
# where timing every robot of M = 10,000 took most of the python CBF's budget.
ROBOT_SAMPLE = 200
# QP cells above this M skip the closed-loop view (its pass costs a QP solve per step of
# a whole run: cbf-central's at M = 1,000 is far slower than its replay), in the bench's
# default plan and in `tubebench timing` unless --closed-loop-max-robots says otherwise
CLOSED_LOOP_MAX_ROBOTS = 50
# Work refused before it starts unless --yes (bench.commands.checks.check_work): a run of
# more steps, a sweep of more runs, an animation of more frames or wider frames than this
MAX_STEPS = 10_000_000  # simulate: t_max / dt (the presets: 4,000-12,000)
MAX_RUNS = 20_000  # safety, robustness: closed-loop runs (the full robustness grid: ~5,000)
MAX_FRAMES = 20_000  # animate: frames (a 120 s run at 10 frames per second: 1,200)
MAX_WIDTH_PX = 7_680  # animate: frame width (8K)
VIDEO_FPS = (1.0, 240.0)  # animate: --fps x --speed, frames per second of the video

# Robot and sensing models (docs/METHODS.md 3.1): the words of --noise-model, --robot-model.
NOISE_MODELS = ("shared", "per-observer")
ROBOT_MODELS = ("single", "first-order", "double", "acceleration")
# ``acceleration`` robots (p_dot = v, v_dot = a, |a| <= a_max): the inner velocity loop
# a = k_v (v_cmd - v), clipped to a_max, through which velocity-commanding controllers drive
# them (METHODS.md 3.1); k_v = 1 / tau, so --tau defaults to 1 / ACCEL_INNER_KV there.
ACCEL_INNER_KV = 10.0  # [1/s]
ACCEL_MODEL = "acceleration"

# The robustness sweep (docs/METHODS.md 3.2): its default grid, one axis at a time.
ROBUSTNESS_SCENARIOS = SAFETY_SCENARIOS
ROBUSTNESS_SEEDS = 10
ROBUSTNESS_LEVELS = {
    "sensing-noise": (0.005, 0.01, 0.02, 0.05),  # sigma [m]
    "latency": (0.02, 0.05, 0.1, 0.2),  # tau_d [s]
    "dropout": (0.1, 0.3, 0.5),  # p [-]
    "control-period": (0.001, 0.005, 0.01, 0.02, 0.05),  # T_c [s], at dt = ROBUSTNESS_FINE_DT
    "tau": (0.05, 0.1, 0.2, 0.5),  # first-order lag [s]
    "a-max": (20.0, 10.0, 5.0, 2.0),  # double integrator, tau = 0 [m/s^2]
}
ROBUSTNESS_FINE_DT = 0.001  # integration step of the control-period axis [s]
MARGIN_GRID = (0.01, 0.02, 0.04, 0.08)  # robust margins delta tried after delta = 0 [m]
