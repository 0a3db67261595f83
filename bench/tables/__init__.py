"""The results tables (METHODS.md section 6): what their rows are, how they are read,
written, resumed and filled.

:mod:`.schema` (columns, dtypes, keys, versions), :mod:`.table_file` (strict reads and
migrations), :mod:`.settings` (a cell's settings), :mod:`.resume` (which cells are done)
and :mod:`.sweep` (running a list of cells into a table).
"""
