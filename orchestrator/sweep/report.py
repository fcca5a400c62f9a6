"""A sweep's ``summary.md`` and the figures its ``[[sweep.plot]]`` tables ask for.

heatmap       one panel per metric over two grid factors (``x``, ``y``); a cell
              is the median over the runs at that point (all the Monte Carlo
              samples, and any other grid factor); a cell without an ok run
              is grey with its status.
distribution  one panel per metric: a histogram per value of the grid factor
              ``by`` (all runs if none), with its median, 5th and 95th percentiles
              in the legend and in summary.md.

Runs that are not "ok" are left out of every statistic and listed apart.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .design import Design
from .driver import SweepResult


def _num(text: str) -> float:
    try:
        return float(text)
    except (TypeError, ValueError):
        return math.nan


def _key(text: str):
    v = _num(text)
    return (0, v, "") if math.isfinite(v) else (1, 0.0, text)


def _label(text: str) -> str:
    v = _num(text)
    return f"{v:g}" if math.isfinite(v) else text


def _groups(rows: list[dict], by: str | None) -> dict[str, list[dict]]:
    if by is None:
        return {"all runs": rows}
    out: dict[str, list[dict]] = {}
    for r in sorted(rows, key=lambda r: _key(r[by])):
        out.setdefault(r[by], []).append(r)
    return out


def _stats(x: np.ndarray) -> dict:
    x = x[np.isfinite(x)]
    if not x.size:
        return {"n": 0}
    p5, med, p95 = np.percentile(x, [5, 50, 95])
    return {"n": int(x.size), "median": float(med), "mean": float(np.mean(x)), "p5": float(p5), "p95": float(p95),
            "min": float(np.min(x)), "max": float(np.max(x))}


def _fmt(v: float) -> str:
    if not math.isfinite(v):
        return "-"
    return f"{v:.4g}" if 1e-3 <= abs(v) < 1e4 or v == 0 else f"{v:.3e}"


def heatmap(rows: list[dict], plot: dict, path: Path) -> tuple[Path, list[str]]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    xs = sorted({r[plot["x"]] for r in rows}, key=_key)
    ys = sorted({r[plot["y"]] for r in rows}, key=_key)
    vals = plot["values"]
    ncol = len(vals) if len(vals) <= 3 else math.ceil(len(vals) / 2)
    nrow = math.ceil(len(vals) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.6 * ncol + 0.8, (0.32 * len(ys) + 1.9) * nrow),
                             constrained_layout=True, squeeze=False)
    for ax in axes.flat[len(vals):]:
        ax.set_visible(False)
    md = []
    for ax, metric in zip(axes.flat, vals):
        z = np.full((len(ys), len(xs)), np.nan)
        notes = {}
        for i, y in enumerate(ys):
            for j, x in enumerate(xs):
                cell = [r for r in rows if r[plot["x"]] == x and r[plot["y"]] == y]
                ok = np.array([_num(r[metric]) for r in cell if r["status"] == "ok"])
                ok = ok[np.isfinite(ok)]
                if ok.size:
                    z[i, j] = float(np.median(ok))
                elif cell:
                    notes[(i, j)] = cell[0]["status"]
        finite = z[np.isfinite(z)]
        norm = None
        if finite.size and finite.min() > 0 and finite.max() / finite.min() > 20:
            norm = LogNorm(finite.min(), finite.max())
        cmap = matplotlib.colormaps["viridis"].with_extremes(bad="0.8")
        im = ax.imshow(np.ma.masked_invalid(z), origin="lower", aspect="auto", cmap=cmap, norm=norm)
        ax.set_xticks(range(len(xs)), [_label(x) for x in xs])
        ax.set_yticks(range(len(ys)), [_label(y) for y in ys])
        ax.set_xlabel(plot["x"])
        ax.set_ylabel(plot["y"])
        ax.set_title(metric)
        for i in range(len(ys)):
            for j in range(len(xs)):
                text = _fmt(z[i, j]) if math.isfinite(z[i, j]) else notes.get((i, j), "")
                ax.text(j, i, text, ha="center", va="center", fontsize=7,
                        color="w" if math.isfinite(z[i, j]) else "k")
        fig.colorbar(im, ax=ax, shrink=0.85)
        md += [f"### {metric} (median over the runs at each point)", "",
               f"| {plot['y']} \\ {plot['x']} | " + " | ".join(_label(x) for x in xs) + " |",
               "|---|" + "---|" * len(xs)]
        for i, y in reversed(list(enumerate(ys))):
            md.append(f"| {_label(y)} | " + " | ".join(
                _fmt(z[i, j]) if math.isfinite(z[i, j]) else f"({notes.get((i, j), '-')})" for j in range(len(xs))) + " |")
        md.append("")
    if plot.get("title"):
        fig.suptitle(plot["title"])
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path, md


def sensitivity(rows: list[dict], plot: dict, factors: list[str]) -> list[str]:
    """Pearson correlation of each plotted metric with each Monte Carlo factor, per group:
    which unknown drives which spread."""
    by = plot.get("by")
    groups = _groups(rows, by)
    md = ["Correlation (Pearson r over the ok runs) of each metric with each varied factor:", "",
          "| metric | " + (f"{by} | " if by else "") + " | ".join(factors) + " |",
          "|---|" + ("---|" if by else "") + "---|" * len(factors)]
    for metric in plot["values"]:
        for g, grs in groups.items():
            ok = [r for r in grs if r["status"] == "ok"]
            y = np.array([_num(r[metric]) for r in ok])
            cells = []
            for f in factors:
                x = np.array([_num(r[f]) for r in ok])
                sel = np.isfinite(x) & np.isfinite(y)
                good = sel.sum() > 2 and np.std(x[sel]) > 0 and np.std(y[sel]) > 0
                cells.append(f"{np.corrcoef(x[sel], y[sel])[0, 1]:+.2f}" if good else "-")
            md.append(f"| {metric} | " + (f"{_label(g)} | " if by else "") + " | ".join(cells) + " |")
    return md + [""]


def distribution(rows: list[dict], plot: dict, path: Path) -> tuple[Path, list[str]]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    by = plot.get("by")
    groups = _groups(rows, by)
    vals = plot["values"]
    ncol = min(len(vals), 3)
    nrow = math.ceil(len(vals) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.8 * ncol, 3.4 * nrow), constrained_layout=True, squeeze=False)
    md = ["| metric | " + (f"{by} | " if by else "") + "ok / runs | median | mean | 5 % | 95 % | max |",
          "|---|" + ("---|" if by else "") + "---|---|---|---|---|---|"]
    for k, metric in enumerate(vals):
        ax = axes[k // ncol][k % ncol]
        all_ok = np.array([_num(r[metric]) for r in rows if r["status"] == "ok"])
        all_ok = all_ok[np.isfinite(all_ok)]
        bins = np.histogram_bin_edges(all_ok, bins=20) if all_ok.size > 1 else 10
        for gi, (g, grs) in enumerate(groups.items()):
            x = np.array([_num(r[metric]) for r in grs if r["status"] == "ok"])
            s = _stats(x)
            name = f"{by} = {_label(g)}" if by else g
            if s["n"]:
                ax.hist(x[np.isfinite(x)], bins=bins, histtype="step", lw=1.5, color=f"C{gi}",
                        label=f"{name}: median {_fmt(s['median'])} (5-95 %: {_fmt(s['p5'])} .. {_fmt(s['p95'])})")
                ax.axvline(s["median"], color=f"C{gi}", ls="--", lw=1)
                md.append(f"| {metric} | " + (f"{_label(g)} | " if by else "")
                          + f"{s['n']} / {len(grs)} | {_fmt(s['median'])} | {_fmt(s['mean'])} | {_fmt(s['p5'])} | "
                          + f"{_fmt(s['p95'])} | {_fmt(s['max'])} |")
            else:
                md.append(f"| {metric} | " + (f"{_label(g)} | " if by else "") + f"0 / {len(grs)} | - | - | - | - | - |")
        ax.set_xlabel(metric)
        ax.set_ylabel("runs")
        ax.legend(fontsize=6.5, loc="best", framealpha=0.85)
        ax.margins(y=0.25)   # room for the legend above the bars
        ax.grid(alpha=0.3)
    for k in range(len(vals), nrow * ncol):
        axes[k // ncol][k % ncol].set_visible(False)
    if plot.get("title"):
        fig.suptitle(plot["title"])
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path, md + [""]


def write_report(design: Design, res: SweepResult, out: Path) -> list[Path]:
    """summary.md and one PNG per [[sweep.plot]]; the paths written."""
    from .design import describe

    out = Path(out)
    rows = [res.rows[i] for i in sorted(res.rows)]
    ok = [r for r in rows if r["status"] == "ok"]
    lines = [f"# Sweep {Path(design.source).stem}", "", describe(design) + ".", "",
             f"- base scenario: `{design.scenario}`",
             f"- {len(rows)} runs in the table, {len(ok)} ok, {len(rows) - len(ok)} not ok; "
             f"this invocation computed {res.n_computed} on {res.executor}"
             + (f" in {res.wall_s:.1f} s ({res.runs_per_minute:.1f} runs/min, after {res.setup_s:.1f} s "
                "of worker start-up)" if res.n_computed else ""),
             f"- table: `{res.table.name}` (one row per run; reproduce run I with "
             f"`slfm sweep {design.source} --reproduce I`)", ""]
    written = []
    for k, plot in enumerate(design.plots):
        name = f"{plot['kind']}_{k}.png" if len(design.plots) > 1 else f"{plot['kind']}.png"
        fn = heatmap if plot["kind"] == "heatmap" else distribution
        png, md = fn(rows, plot, out / name)
        if plot["kind"] == "distribution" and design.vary:
            md += sensitivity(rows, plot, [f.column for f in design.vary])
        written.append(png)
        lines += [f"## {plot.get('title') or plot['kind']}", "", f"![{plot['kind']}]({name})", ""] + md
    bad = [r for r in rows if r["status"] != "ok"]
    if bad:
        value_cols = design.value_columns()
        lines += ["## Runs that are not ok", "", "| run | " + " | ".join(value_cols) + " | status | error |",
                  "|---|" + "---|" * len(value_cols) + "---|---|"]
        for r in bad[:50]:
            err = (r["error"] or "").replace("|", "\\|")
            lines.append(f"| {r['run']} | " + " | ".join(_label(r[c]) for c in value_cols) + f" | {r['status']} | {err} |")
        if len(bad) > 50:
            lines.append(f"| ... | {len(bad) - 50} more in the table |")
        lines.append("")
    path = out / "summary.md"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return [path, *written]
