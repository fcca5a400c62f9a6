"""paper_soft (five FMUs, 14 s at 1 ms) on the native blocks as FMI 2.0 and as FMI 3.0 FMUs,
and with the controller group as one container FMU (slfm export-fmu, fmpy's container).

Prints, best of N in-process runs, the stepping loop's wall time and microseconds
per communication step of each set, and whether the FMI 3.0 run's results equal
the FMI 2.0 run's (they must: same model code, same master).

    .venv/bin/python benchmarks/fmi3_speed.py [--runs N]
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from orchestrator.api import load_scenario, run_scenario  # noqa: E402
from orchestrator.export_fmu import export_fmu  # noqa: E402

MODELS = {"plant": "FlexibleLinkPlant", "traj": "Trajectory", "imp": "Impedance", "ttarc": "TTARC",
          "obs": "ForceObserver"}


def best(scenario, fmu: dict, runs: int):
    times, result = [], None
    for _ in range(runs):
        result = run_scenario(scenario, fmu=fmu)
        assert result.status == "ok", result.error
        times.append(result.meta["metrics"]["stepping_wall_time_s"])
    return min(times), result


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    args = ap.parse_args()
    scenario = ROOT / "scenarios" / "paper_soft.toml"
    n = load_scenario(scenario).experiment.n_steps
    sets = {f"FMI {v} native": {c: str(ROOT / "fmus" / d / f"{m}.fmu") for c, m in MODELS.items()}
            for v, d in (("2.0", "native"), ("3.0", "native3"))}
    rows = {}
    for label, fmu in sets.items():
        rows[label] = best(scenario, fmu, args.runs)
    with tempfile.TemporaryDirectory() as td:
        sc = load_scenario(scenario, {"fmu": sets["FMI 2.0 native"]})
        _, rest, _ = export_fmu(sc, ["traj", "imp", "ttarc", "obs"], Path(td) / "Controller.fmu")
        rows["container + plant (FMI 2.0)"] = best(rest, {}, args.runs)
    same = all(np.array_equal(rows["FMI 2.0 native"][1].data[k], rows["FMI 3.0 native"][1].data[k])
               for k in rows["FMI 2.0 native"][1].data.dtype.names)
    print(f"paper_soft, {n} steps, best of {args.runs} runs (stepping loop only)")
    for label, (t, _) in rows.items():
        print(f"  {label:28s} {t:7.3f} s  {1e6 * t / n:7.1f} us/step")
    t2, t3 = rows["FMI 2.0 native"][0], rows["FMI 3.0 native"][0]
    print(f"  FMI 3.0 / FMI 2.0: {t3 / t2:.2f}; FMI 3.0 results identical to FMI 2.0: {same}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
