"""The ``safemotion`` subcommands that run the planner and the controllers (plan, track,
local, rcm, compare, evaluate).

Each module here defines ``register(subparsers)`` that adds one or more subcommands whose
handler (``set_defaults(func=...)``) takes the parsed arguments and returns an exit code.
:mod:`safemotion_app.cli` registers every module of this package in alphabetical order, so a
new command is a new file, not an edit of the CLI.
"""
