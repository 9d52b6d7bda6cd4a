"""``safemotion reproduce [--json] [--out DIR] [--fast]``: check the papers' claims
(:mod:`safemotion_app.claims`) and write ``claims.md`` and ``claims.json`` to ``DIR``
(default ``results/claims/``).

Prints a table (or, with ``--json``, one object ``{"claims": [...]}``); one progress line per
claim on stderr (quiet with ``--json``). ``--fast`` runs only the live claims that take
seconds (1, 2, 3, 6, 7) and writes nothing. Exit code 0 whatever the verdicts (read them).
"""

from __future__ import annotations

import argparse
import datetime
import json
import sys
import time
from pathlib import Path
from typing import Any

from safemotion_app.claims import RESULTS

DEFAULT_OUT = RESULTS / "claims"


def register(subparsers: Any) -> None:
    s = subparsers.add_parser("reproduce", help="check the papers' claims (claims table)")
    s.add_argument("--json", action="store_true", help="print one JSON object")
    s.add_argument("--out", default=str(DEFAULT_OUT), help="output directory")
    s.add_argument("--fast", action="store_true", help="only the fast live claims; no files")
    s.set_defaults(func=cmd_reproduce)


def run_claims(fast_only: bool = False, quiet: bool = False) -> list[dict[str, Any]]:
    """Every claim's record, in order (only :data:`~safemotion_app.claims.FAST` ones if
    ``fast_only``); a progress line per claim on stderr unless ``quiet``."""
    from safemotion_app.claims import CLAIMS

    records = []
    for cid, fn, fast in CLAIMS:
        if fast_only and not fast:
            continue
        t0 = time.perf_counter()
        if not quiet:
            print(f"claim {cid}: {fn.__doc__.splitlines()[0] if fn.__doc__ else ''}",
                  file=sys.stderr)  # fmt: skip
        rec = fn()
        if not quiet:
            dt = time.perf_counter() - t0
            print(f"claim {cid}: {rec['verdict']} ({dt:.1f} s)", file=sys.stderr)
        records.append(rec)
    return records


def cmd_reproduce(args: argparse.Namespace) -> int:
    from safemotion.io import atomic_path
    from safemotion_app.claims import markdown

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        from safemotion.exceptions import SafemotionError

        raise SafemotionError(f"--out {out}: not a directory")
    records = run_claims(args.fast, quiet=args.json)
    generated = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    if not args.fast:
        out.mkdir(parents=True, exist_ok=True)
        with atomic_path(out / "claims.json") as tmp:
            Path(tmp).write_text(
                json.dumps({"generated_utc": generated, "claims": records}, indent=2) + "\n"
            )
        with atomic_path(out / "claims.md") as tmp:
            Path(tmp).write_text(markdown(records, generated))
    if args.json:
        print(json.dumps({"claims": records}, allow_nan=False))
        return 0
    from rich.console import Console
    from rich.table import Table

    table = Table(title="the papers' claims")
    for col in ("id", "paper", "section", "verdict", "reason"):
        table.add_column(col, overflow="fold")
    for r in records:
        table.add_row(
            str(r["id"]), r["paper"].split(" ")[0], r["section"], r["verdict"], r["reason"]
        )
    Console().print(table)
    if not args.fast:
        print(f"wrote {out / 'claims.md'} and {out / 'claims.json'}")
    return 0
