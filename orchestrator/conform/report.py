"""The conformance report: report.md (one row per property) and a figure of the runs."""
from __future__ import annotations

from pathlib import Path

from .contract import fmt


def write_figure(panels, path: Path, title: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(panels), 1, figsize=(8, 2.6 * len(panels)), squeeze=False)
    for ax, p in zip(axes[:, 0], panels):
        for label, t, v in p.curves:
            ax.plot(t, v, label=label, lw=1.0)
        for label, y in p.hlines:
            ax.axhline(y, color="k", ls="--", lw=0.8, label=label)
        ax.set_title(p.title, fontsize=9)
        ax.set_ylabel(p.ylabel)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|")


def write_report(report, out: Path, figure: bool = True) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    files = []
    title = f"{report.fmu.name} against the {report.kind} contract"
    lines = [f"# {title}", "",
             f"- FMU: `{report.fmu}`",
             f"- map: `{report.map_file}`" if report.map_file else "- map: none (contract names)",
             "- parameters given: " + (", ".join(f"`{k} = {v}`" for k, v in report.params.items()) or "none"),
             f"- result: **{'all properties hold' if report.ok else 'FAILED'}** ({report.summary()})",
             "- properties and tolerances: docs/conformance.md", "",
             "| status | property | what was checked | measured | limit | note |", "|---|---|---|---|---|---|"]
    for o in report.outcomes:
        measured = "" if o.measured is None else f"{fmt(o.measured)} {o.unit}".strip()
        lines.append(f"| {o.status} | `{o.prop}` | {_cell(o.what)} | {measured} | {_cell(o.limit)} | {_cell(o.why)} |")
    if figure and report.panels:
        fig = write_figure(report.panels, out / "conform.png", title)
        files.append(fig)
        lines += ["", f"![runs]({fig.name})"]
    if report.scenarios:
        again = "slfm run FILE" + (f" --map {report.kind}={report.map_file}" if report.map_file else "")
        lines += ["", f"Runs (scenario files; repeat one with `{again}`):", ""]
        lines += [f"- `{name}`: `{p.relative_to(out) if p.is_relative_to(out) else p}`"
                  for name, p in report.scenarios.items()]
    md = out / "report.md"
    md.write_text("\n".join(lines) + "\n")
    return [md, *files]
