"""The timing protocol: recorded states, timed calls, summaries (:mod:`.protocol`), and the
sweep's timing cells with their keys and the reference-states cache (:mod:`.cells`).

The method is written down in docs/METHODS.md, section 5.
"""
