"""The paper's swarm parameters that the preset scenarios share (section V-A, METHODS.md 2.8).

PAPER_APF: the APF parameters of sections V-A, V-B, V-D, k2 = k3 = 1, eps = 1e-6.
PAPER_SPEEDS: the maximum speeds v_m of paper-sine's columns, front to back [m/s].
"""

from __future__ import annotations

PAPER_APF = {"k2": 1.0, "k3": 1.0, "eps_m": 1e-6, "eps_t": 1e-6, "eps_s": 1e-6}
PAPER_SPEEDS = (0.9, 1.6, 2.3, 3.0)
