"""One module per ``tubebench`` subcommand.

Each module defines ``add_parser(subparsers)`` (which registers the command and
its options, with help text that reads like the README) and ``run(args) -> int``.
Heavy imports go inside ``run`` so that ``tubebench --help`` stays fast.
"""
