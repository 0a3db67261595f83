"""The CI performance-regression check: calibration workloads (:mod:`.calibration`), the
measurement and its plan (:mod:`.check`), and the pure comparison with a baseline
(:mod:`.compare`). The method is written down in docs/METHODS.md, section 7.
"""
