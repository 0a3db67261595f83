"""One module per ``tubebench`` subcommand, and the options they share.

Each command module defines ``add_parser(subparsers)`` (which registers the command
and its options, with help text that reads like the README) and ``run(args) -> int``.
Options that two commands share are defined once in :mod:`.common_args`, from the
value parsers of :mod:`.parsers`; no command imports another. Heavy imports go inside
``run`` so that ``tubebench --help`` stays fast.
"""
