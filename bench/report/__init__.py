"""REPORT.md and its figures, from the CSV files of a result folder.

:mod:`.document` assembles the report (:func:`~bench.report.document.build_report`,
:func:`~bench.report.document.write_report`); one module per section (:mod:`.speed`,
:mod:`.safety`, :mod:`.claims`); :mod:`.markdown` formats tables and numbers;
:mod:`.figures` draws the timing figures and :mod:`.sim_figures` the figures of one run,
both in the one figure style of :mod:`.style` (resolution, fonts, colours).
:mod:`.inputs` reads a folder once for both renderers: REPORT.md and the interactive,
offline ``REPORT.html`` (:mod:`.html_page`, with the plotly figures of :mod:`.html_figures`
and the forest plots of :mod:`.html_forest`).
"""
