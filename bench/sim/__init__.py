"""The closed loop (METHODS.md sections 2-3): scenarios, the runner and what it reads.

:mod:`.scenarios` (``Scenario``, the presets, ``get``), :mod:`.scenario_checks` (the
checks before a run), :mod:`.scenario_toml` (scenarios from TOML files),
:mod:`.runner` (the loop, ``run``), :mod:`.robots` and :mod:`.sensing` (the robot and
sensing model), :mod:`.metrics` (per-step and per-run safety metrics),
:mod:`.trajectories` (saved runs), :mod:`.state_sampler` (the states a run keeps
without its trajectory) and :mod:`.memory` (the memory of a ``dense`` run).
Nothing here reads or writes a results table (``bench.tables``): docs/ARCHITECTURE.md.
"""
