"""The timing protocol (docs/METHODS.md, section 5) and the cells of a timing sweep.

:mod:`.protocol` (the two timed views: replay of recorded states, closed loop),
:mod:`.states` (recording the states), :mod:`.samples` (the timed calls of a pass),
:mod:`.summary` (a pass's statistics in a unit, one ``timing.csv`` row) and
:mod:`.cells` (timing cells, their keys, the reference-states cache, a sweep's cells).
"""
