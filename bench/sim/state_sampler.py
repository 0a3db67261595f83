"""The swarm states a run keeps instead of its whole trajectory (METHODS.md 3 and 5).

A run records its trajectory (T+1, M, 2) only when asked (figures, animation,
``--save-trajectory``: ``runner.run(..., record_trajectory=True)``). A run that needs a
few of its states, such as the reference run of the timing's recorded states
(``bench.timing.states``), hands the runner a :class:`StateSampler` instead: the runner
offers it each step's trajectory row (built only for the steps it wants), and it keeps

- always, the rows of the steps it was given (``steps``: the K evenly spaced steps of a
  run that goes its whole horizon, known before it starts);
- besides, every row while the rows kept take at most ``buffer_bytes`` (a bounded
  buffer: a short run, or one of few robots, keeps all of its steps, so any step can be
  picked once the run is over). Past the budget it drops the buffer and keeps ``steps``
  only.

Its rows are the trajectory's rows bit for bit (the same array the runner would append
to the trajectory). Under a robot model with a velocity state (METHODS.md 3.1) the runner
hands it each kept step's velocities too (``velocity_rows``, (M, 2) [m/s], NaN alike).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from numpy.typing import NDArray

# Every row is kept while the rows take at most this [bytes], 32 MiB: the 1001 rows of a
# run of 1000 steps of 2,000 robots (32.0 MB).
BUFFER_BYTES = float(1 << 25)


class StateSampler:
    """Keeps the trajectory rows of chosen steps while a run goes (module docstring).

    steps: the steps always kept (0 = the start). buffer_bytes: every step's row is kept
    too while all rows kept take at most this [bytes]. ``rows`` maps a step to its row
    (M, 2), NaN for robots that arrived or left the tube before that step.
    """

    def __init__(self, steps: Iterable[int], buffer_bytes: float = BUFFER_BYTES) -> None:
        self.steps = frozenset(int(s) for s in steps)
        self.buffer_bytes = float(buffer_bytes)
        self.rows: dict[int, NDArray[np.float64]] = {}
        self.velocity_rows: dict[int, NDArray[np.float64]] = {}  # when the runner gives them
        self.every = True  # every step offered so far has its row in ``rows``
        self._bytes = 0

    def wants(self, step: int) -> bool:
        """Whether the row of ``step`` is to be kept (build it only then)."""
        return self.every or step in self.steps

    def keep(
        self,
        step: int,
        row: NDArray[np.float64],
        velocities: NDArray[np.float64] | None = None,
    ) -> None:
        """Keep the row of ``step`` (asked by :meth:`wants`), and its velocities when given;
        past the budget, drop the buffer."""
        self.rows[step] = row
        self._bytes += row.nbytes
        if velocities is not None:
            self.velocity_rows[step] = velocities
            self._bytes += velocities.nbytes
        if self.every and self._bytes > self.buffer_bytes:
            self.every = False
            self.rows = {k: v for k, v in self.rows.items() if k in self.steps}
            self.velocity_rows = {k: v for k, v in self.velocity_rows.items() if k in self.steps}
            kept = [*self.rows.values(), *self.velocity_rows.values()]
            self._bytes = sum(v.nbytes for v in kept)

    def has(self, steps: Iterable[int]) -> bool:
        """Whether the rows of all ``steps`` were kept."""
        return all(int(s) in self.rows for s in steps)
