"""The ``safemotion`` command line.

Every subcommand is a module of :mod:`safemotion_app.commands` (``robots``, ``check``,
``init``, ``curves``, ``massmap``, ``plan``, ``track``, ``evaluate``, ``export``, ``local``,
``rcm``, ``compare``, ``view``, ``sweep``, ``reproduce``), registered in alphabetical order;
the documentation's command-line reference is generated from their parsers.

Exit codes, one convention for every command:

* 0: done;
* 1: the problem has no solution (:class:`~safemotion.exceptions.NoSolutionError`: an
  infeasible plan, a solver that did not converge, a run that does not finish), with the
  diagnosis;
* 2: invalid input (scenario file, a waypoint out of reach, names, arguments, artifacts, an
  unusable or busy output path: one line per problem, no traceback, nothing written);
* 130: interrupted (Ctrl-C): one line, no traceback.

``--json`` prints exactly one JSON object on stdout.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from safemotion.exceptions import NoSolutionError, SafemotionError, ScenarioError

#: Exit codes of every command (module docstring).
EXIT_OK, EXIT_NO_SOLUTION, EXIT_INVALID, EXIT_INTERRUPTED = 0, 1, 2, 130


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="safemotion", description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="command", required=True)
    _register_plugins(sub)
    return p


def _register_plugins(sub: Any) -> None:
    import importlib
    import pkgutil

    import safemotion_app.commands as commands

    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda i: i.name):
        importlib.import_module(f"safemotion_app.commands.{info.name}").register(sub)


def main(argv: list[str] | None = None) -> int:
    from safemotion.codegen import set_progress
    from safemotion_app.outputs import quiet_mujoco_log

    quiet_mujoco_log()  # no MUJOCO_LOG.TXT in the user's working directory
    try:
        args = build_parser().parse_args(argv)
        set_progress(not getattr(args, "json", False))  # --json: stderr quiet, compiling too
        return int(args.func(args))
    except ScenarioError as e:
        for line in e.problems:
            print(line, file=sys.stderr)
        return EXIT_INVALID
    except NoSolutionError as e:
        print(f"no solution: {e}", file=sys.stderr)
        return EXIT_NO_SOLUTION
    except SafemotionError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_INVALID
    except KeyboardInterrupt:
        # on a terminal, end the progress line (written with \r) first
        print(("\n" if sys.stderr.isatty() else "") + "interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
