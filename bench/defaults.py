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
OUT = Path("results/latest")  # where commands write when --out is not given

# Timing protocol (docs/METHODS.md section 5).
REFERENCE_CONTROLLER = "apf"  # the reference run whose states everyone is timed on
STATES = 40  # recorded states per swarm, evenly spaced over the reference run
WARMUP = 2  # untimed warm-up states before each timed pass
