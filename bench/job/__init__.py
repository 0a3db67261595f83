"""The main job of ``tubebench bench`` (what ``make bench`` runs): its plan, its phases
and their budget (:mod:`.run`)."""
