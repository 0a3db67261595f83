"""``python -m bench`` is the ``tubebench`` command."""

from bench.cli import main

raise SystemExit(main())
