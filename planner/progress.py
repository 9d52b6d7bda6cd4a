"""Which problem the OCP's progress lines belong to.

``compare`` solves many OCPs one after the other (the cycle, its detours, the no-safety cycle,
every segment of the bound's parts (c) and (d), the cycle at 2N): a progress line names its
problem, so that ``[ocp] bound (d) segment 3->1: start toppra iter 120`` says what is running.
Callers wrap a solve in :func:`problem`; nested problems join their labels with `` / ``
(``cycle / detour 1->2->1``). The label is a module global: forked start processes inherit it.
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["current", "problem", "say", "unless_named"]

_STACK: list[str] = []


def current(default: str = "cycle") -> str:
    """The label of the problem being solved (``default`` outside any :func:`problem`)."""
    return " / ".join(_STACK) if _STACK else default


@contextmanager
def problem(label: str) -> Iterator[str]:
    """Progress lines inside the block belong to ``label`` (nested in the enclosing one)."""
    _STACK.append(label)
    try:
        yield current()
    finally:
        _STACK.pop()


@contextmanager
def unless_named(label: str) -> Iterator[str]:
    """:func:`problem` ``label`` only when no enclosing block named the problem."""
    if _STACK:
        yield current()
        return
    with problem(label) as full:
        yield full


def say(text: str, verbose: bool = True) -> None:
    """One progress line on stderr (nothing unless ``verbose``)."""
    if verbose:
        print(text, file=sys.stderr, flush=True)
