"""``make demo``: the main job.  Runs the paper's two contact scenarios and the
plant's open-loop pulse response, and writes, per scenario,
``results/<scenario>/``: the result CSV and metadata, a figure and (for the
closed-loop scenarios) ``report.md``."""
from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"
MAIN = ("paper_soft", "paper_stiff", "plant_pulse")


def main(out: Path, quiet: bool = False) -> int:
    from orchestrator.analysis import report
    from orchestrator.api import run_scenario

    names = [n for n in MAIN if (SCENARIOS / f"{n}.toml").is_file()]
    for name in names:
        target = out / name
        result = run_scenario(SCENARIOS / f"{name}.toml", out_dir=target, quiet=quiet)
        written = report.write(name, result, target)
        if not quiet:
            for p in written:
                print(f"wrote {p}")
        if result.status != "ok":
            print(f"slfm demo: {name} failed: {result.meta.get('error')}")
            return 1
    return 0
