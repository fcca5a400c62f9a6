"""paper_soft (five FMUs, 14 s at 1 ms) on the native blocks as FMI 2.0 and as FMI 3.0 FMUs,
and with the controller group as one container FMU (slfm export-fmu: ours and fmpy's).

Prints, best of N in-process runs (the sets alternating), the stepping loop's wall time and microseconds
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


def interleaved(cases: dict, runs: int) -> dict:
    """Best stepping time of each case over ``runs`` rounds, the cases alternating within a
    round, so that the load of a shared machine drifting over the minutes touches them alike."""
    out: dict = {}
    for _ in range(runs):
        for label, (scenario, fmu) in cases.items():
            r = run_scenario(scenario, fmu=fmu)
            assert r.status == "ok", r.error
            t = r.meta["metrics"]["stepping_wall_time_s"]
            if label not in out or t < out[label][0]:
                out[label] = (t, r)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=7)
    args = ap.parse_args()
    scenario = ROOT / "scenarios" / "paper_soft.toml"
    n = load_scenario(scenario).experiment.n_steps
    sets = {f"FMI {v} native": {c: str(ROOT / "fmus" / d / f"{m}.fmu") for c, m in MODELS.items()}
            for v, d in (("2.0", "native"), ("3.0", "native3"))}
    with tempfile.TemporaryDirectory() as td:
        sc = load_scenario(scenario, {"fmu": sets["FMI 2.0 native"]})
        cases = {label: (scenario, fmu) for label, fmu in sets.items()}
        for kind in ("slfm", "fmpy"):
            _, rest, _ = export_fmu(sc, ["traj", "imp", "ttarc", "obs"], Path(td) / kind / "Controller.fmu",
                                    container=kind)
            cases[f"{kind} container + plant"] = (rest, {})
        rows = interleaved(cases, args.runs)
    same = all(np.array_equal(rows["FMI 2.0 native"][1].data[k], rows["FMI 3.0 native"][1].data[k])
               for k in rows["FMI 2.0 native"][1].data.dtype.names)
    print(f"paper_soft, {n} steps, best of {args.runs} interleaved runs (stepping loop only)")
    for label, (t, _) in rows.items():
        print(f"  {label:28s} {t:7.3f} s  {1e6 * t / n:7.1f} us/step")
    t2, t3 = rows["FMI 2.0 native"][0], rows["FMI 3.0 native"][0]
    print(f"  FMI 3.0 / FMI 2.0: {t3 / t2:.2f}; FMI 3.0 results identical to FMI 2.0: {same}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
