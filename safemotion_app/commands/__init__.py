"""The ``safemotion`` subcommands, one module each.

Each module here defines ``register(subparsers)`` that adds one or more subcommands whose
handler (``set_defaults(func=...)``) takes the parsed arguments and returns an exit code.
:mod:`safemotion_app.cli` registers every module of this package in alphabetical order, so a
new command is a new file, not an edit of the CLI.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np


def print_json(obj: Any) -> None:
    """Print ``obj`` as one indented JSON object (numpy arrays and scalars as lists and
    numbers)."""
    print(json.dumps(obj, indent=2, default=_json_default))


def _json_default(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    raise TypeError(f"not JSON serialisable: {type(x)}")
