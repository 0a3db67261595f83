"""The main job of ``tubebench bench`` (what ``make bench`` runs): :mod:`.run` (the job and
``bench.json``), :mod:`.plan` (what it runs), one module per phase (:mod:`.timing_phase`,
:mod:`.figures_phase`, :mod:`.safety_phase`) and :mod:`.reference` (the reference copy)."""
