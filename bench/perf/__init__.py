"""The CI performance-regression check (docs/METHODS.md, section 7): calibration workloads
(:mod:`.calibration`), the plan, measurement and whole check (:mod:`.check`), the pure
comparison with its verdicts and tolerances (:mod:`.compare`), the baseline file
(:mod:`.baseline`) and the printed tables (:mod:`.table`).
"""
