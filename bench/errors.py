"""Input errors of the harness itself (the CLI prints them as one line and exits 2).

Tubes, controllers, scenarios and result files have their own error classes
(``TubeError``, ``ControllerError``, ``ScenarioError``, ``SchemaError``); this one
covers the rest: option values, missing result folders, run settings.
"""


class UsageError(ValueError):
    """A bad option or argument; the message names it and the accepted values."""
