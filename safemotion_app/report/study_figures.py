"""Figures of a study (PNG, matplotlib Agg, written atomically): for every ``plot`` entry,

* one axis: a curve of the value over the axis, one line per method (``fig_<metric>.png``);
* two or more axes: a heat map over the first two per method (``fig_<metric>_<method>.png``),
  one panel per combination of the other axes' values;
* random samples: a scatter over the first one or two sampled paths, coloured by the value.

A ratio entry (``cycle_time_s[ocp] / cycle_time_s[toppra]``) is one value per point. Points
without a value (a failed method, no cycle time) are drawn as grey crosses, never dropped.
"""

from __future__ import annotations

import itertools
import math
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from safemotion_app.report.style import save_png  # noqa: E402
from safemotion_app.sweep.study import RATIO, Study  # noqa: E402

MAX_PANELS = 6


def _slug(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "_", text.lower()).strip("_")


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.3g}"
    return str(v)


def series(
    study: Study, rows: Sequence[dict[str, Any]], entry: str
) -> dict[str, dict[int, float | None]]:
    """``{label: {point: value}}`` for a plot entry: per method for a metric, one ratio."""
    by = {(r["point"], r["method"]): r for r in rows}
    points = sorted({r["point"] for r in rows})

    def value(point: int, method: str, name: str) -> float | None:
        r = by.get((point, method))
        v = None if r is None or r["status"] != "ok" else r.get(name)
        return (
            float(v)
            if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            else None
        )

    m = RATIO.match(entry)
    if m is not None:
        num, a, den, b = m.groups()
        out: dict[int, float | None] = {}
        for p in points:
            x, y = value(p, a, num), value(p, b, den)
            out[p] = x / y if x is not None and y not in (None, 0.0) else None
        return {f"{num}[{a}] / {den}[{b}]": out}
    result = {}
    for method in study.spec.methods:
        vals = {p: value(p, method, entry) for p in points}
        if any(v is not None for v in vals.values()):
            result[method] = vals
    return result


def write_figures(study: Study, rows: Sequence[dict[str, Any]], out_dir: Path) -> list[Path]:
    """Every figure of the study's ``plot`` entries; the paths written."""
    if not rows:
        return []
    params = {r["point"]: {c: r[c] for c in study.columns} for r in rows}
    out: list[Path] = []
    for entry in study.spec.plot:
        data = series(study, rows, entry)
        if not data:
            continue
        if study.spec.random is not None:
            for label, vals in data.items():
                out.append(_scatter(study, params, label, vals, entry, Path(out_dir)))
        elif len(study.columns) == 1:
            out.append(_curve(study, params, data, entry, Path(out_dir)))
        else:
            for label, vals in data.items():
                out.append(_heatmap(study, params, label, vals, entry, Path(out_dir)))
    return out


def _name(entry: str, label: str | None) -> str:
    m = RATIO.match(entry)
    if m is not None:
        num, a, den, b = m.groups()
        return f"fig_{_slug(num)}_{_slug(a)}_over_{_slug(den)}_{_slug(b)}.png"
    return f"fig_{_slug(entry)}" + (f"_{_slug(label)}" if label else "") + ".png"


def _numeric(values: Sequence[Any]) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def _curve(
    study: Study,
    params: dict[int, dict[str, Any]],
    data: dict[str, dict[int, float | None]],
    entry: str,
    out_dir: Path,
) -> Path:
    assert study.spec.axes is not None
    axis = study.spec.axes[0]
    grid = axis.grid()
    numeric = _numeric(grid)
    xpos = {repr(v): (float(v) if numeric else float(i)) for i, v in enumerate(grid)}
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for label, vals in data.items():
        pts = sorted(vals)
        x = np.array([xpos[repr(params[p][axis.label])] for p in pts])
        y = np.array([np.nan if vals[p] is None else vals[p] for p in pts], dtype=float)
        (line,) = ax.plot(x, y, "o-", label=label, lw=1.8)
        miss = np.isnan(y)
        if miss.any():  # at the foot of the axes, in the line's colour
            ax.plot(
                x[miss],
                np.full(miss.sum(), 0.03),
                "x",
                color=line.get_color(),
                ms=9,
                transform=ax.get_xaxis_transform(),
                label=f"{label}: no value",
            )
    if not numeric:
        ax.set_xticks(range(len(grid)), [_fmt(v) for v in grid], rotation=30)
    ax.set_xlabel(axis.label)
    ax.set_ylabel(entry)
    ax.set_title(f"{study.name}: {entry}")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return save_png(fig, out_dir / _name(entry, None))


def _heatmap(
    study: Study,
    params: dict[int, dict[str, Any]],
    label: str,
    vals: dict[int, float | None],
    entry: str,
    out_dir: Path,
) -> Path:
    axes = study.spec.axes
    assert axes is not None
    ax_x, ax_y, rest = axes[0], axes[1], axes[2:]
    gx, gy = ax_x.grid(), ax_y.grid()
    combos = list(itertools.product(*(a.grid() for a in rest)))[:MAX_PANELS]
    finite = [v for v in vals.values() if v is not None]
    vmin, vmax = (min(finite), max(finite)) if finite else (0.0, 1.0)
    fig, panels = plt.subplots(
        1, len(combos), figsize=(1.2 + 4.6 * len(combos), 4.4), squeeze=False
    )
    mesh = None
    for panel, combo in zip(panels[0], combos, strict=False):
        Z = np.full((len(gy), len(gx)), np.nan)
        missing = np.zeros_like(Z, dtype=bool)
        for p, prm in params.items():
            if any(repr(prm[a.label]) != repr(v) for a, v in zip(rest, combo, strict=True)):
                continue
            i = next(k for k, v in enumerate(gy) if repr(v) == repr(prm[ax_y.label]))
            j = next(k for k, v in enumerate(gx) if repr(v) == repr(prm[ax_x.label]))
            if p in vals and vals[p] is not None:
                Z[i, j] = vals[p]
            else:
                missing[i, j] = True
        mesh = panel.imshow(Z, origin="lower", cmap="viridis", vmin=vmin, vmax=vmax, aspect="auto")
        for i, j in zip(*np.nonzero(missing), strict=True):
            panel.text(j, i, "×", ha="center", va="center", color="grey", fontsize=14)
        if Z.size <= 144:
            span = (vmax - vmin) or 1.0
            for i, j in zip(*np.nonzero(~np.isnan(Z)), strict=True):
                dark = (Z[i, j] - vmin) / span < 0.6  # viridis: light text on the dark end
                panel.text(
                    j,
                    i,
                    f"{Z[i, j]:.3g}",
                    ha="center",
                    va="center",
                    fontsize=7,
                    color="w" if dark else "k",
                )
        panel.set_xticks(range(len(gx)), [_fmt(v) for v in gx], rotation=30)
        panel.set_yticks(range(len(gy)), [_fmt(v) for v in gy])
        panel.set_xlabel(ax_x.label)
        panel.set_ylabel(ax_y.label)
        panel.set_title(
            ", ".join(f"{a.label} = {_fmt(v)}" for a, v in zip(rest, combo, strict=True)) or label,
            fontsize=9,
        )
    if mesh is not None:
        fig.colorbar(mesh, ax=panels[0].tolist(), label=entry)
    fig.suptitle(
        f"{study.name}: {entry}" + ("" if RATIO.match(entry) else f" ({label})") + " (×: no value)"
    )
    return save_png(fig, out_dir / _name(entry, None if RATIO.match(entry) else label))


def _scatter(
    study: Study,
    params: dict[int, dict[str, Any]],
    label: str,
    vals: dict[int, float | None],
    entry: str,
    out_dir: Path,
) -> Path:
    cols = study.columns[:2]
    pts = sorted(vals)
    x = np.array([float(params[p][cols[0]]) for p in pts])
    y = np.array([np.nan if vals[p] is None else vals[p] for p in pts], dtype=float)
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    if len(cols) == 2:
        y2 = np.array([float(params[p][cols[1]]) for p in pts])
        ok = ~np.isnan(y)
        sc = ax.scatter(x[ok], y2[ok], c=y[ok], cmap="viridis")
        ax.scatter(x[~ok], y2[~ok], marker="x", color="grey", label="no value")
        fig.colorbar(sc, ax=ax, label=entry)
        ax.set_ylabel(cols[1])
    else:
        ax.plot(x, y, "o")
        ax.set_ylabel(entry)
    ax.set_xlabel(cols[0])
    ax.set_title(f"{study.name}: {entry} ({label})")
    ax.grid(alpha=0.3)
    return save_png(fig, out_dir / _name(entry, None if RATIO.match(entry) else label))
