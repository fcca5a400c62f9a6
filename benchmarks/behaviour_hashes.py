"""The master's results, byte for byte: sha256 of the CSVs a set of fixed runs
writes, compared with the values recorded in behaviour_hashes.json.

A refactoring of the master must leave every one of them unchanged:

- ``slfm run`` of the four shipped scenarios, and of paper_soft with ``--native``;
- ``slfm export-ssp`` of paper_soft, then ``slfm run`` of the archive;
- a sweep of 4 runs of paper_soft cut to 2 s (its table without the
  ``wall_time_s`` column, the one value that is a measurement);
- with ``--study`` (two more minutes), the deterministic files of ``slfm study``
  (gamma_study.md, ablations.md, gamma.png: everything but its timing line).

    .venv/bin/python benchmarks/behaviour_hashes.py [--study]            # compare; exit 1 on a difference
    .venv/bin/python benchmarks/behaviour_hashes.py [--study] --record   # write the values of what ran anew

Runs go under results/behaviour_hashes/ (a fixed place: the sweep table names
its scenario's path).  About a minute on 2 cores.
"""
from __future__ import annotations

import argparse
import csv
import hashlib
import io
import json
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RECORDED = Path(__file__).with_suffix(".json")
WORK = ROOT / "results" / "behaviour_hashes"
SLFM = str(Path(sys.executable).with_name("slfm"))
SCENARIOS = ("paper_soft", "paper_stiff", "free_motion", "plant_pulse")
STUDY_FILES = ("gamma_study.md", "ablations.md", "gamma.png")


def _slfm(*args) -> None:
    subprocess.run([SLFM, *map(str, args), "--quiet"], check=True, cwd=ROOT)


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _table_without_wall_time(path: Path) -> bytes:
    rows = list(csv.reader(io.StringIO(path.read_text(), newline="")))
    drop = rows[0].index("wall_time_s")
    out = io.StringIO()
    csv.writer(out, lineterminator="\n").writerows([c for j, c in enumerate(r) if j != drop] for r in rows)
    return out.getvalue().encode()


def _sweep_files(d: Path) -> Path:
    """paper_soft at 2 s beside a sweep of 4 Gamma values (one sample each)."""
    text = (ROOT / "scenarios" / "paper_soft.toml").read_text()
    assert "stop = 14.0" in text
    fmus = (ROOT / "fmus").as_posix()
    (d / "paper_soft_2s.toml").write_text(text.replace("stop = 14.0", "stop = 2.0").replace("../fmus", fmus))
    sweep = d / "four_runs.toml"
    sweep.write_text('[sweep]\nscenario = "paper_soft_2s.toml"\nseed = 5\n\n'
                     '[sweep.grid]\n"ttarc.Gamma" = [0.0, 0.2, 0.4, 0.6]\n')
    return sweep


def compute(study: bool = False) -> dict[str, str]:
    shutil.rmtree(WORK, ignore_errors=True)
    WORK.mkdir(parents=True)
    got = {}
    for name in SCENARIOS:
        _slfm("run", f"scenarios/{name}.toml", "--out", WORK / name)
        got[f"run {name}"] = _sha((WORK / name / f"{name}.csv").read_bytes())
    _slfm("run", "scenarios/paper_soft.toml", "--native", "--out", WORK / "native")
    got["run paper_soft --native"] = _sha((WORK / "native" / "paper_soft.csv").read_bytes())
    ssp = WORK / "ssp" / "paper_soft.ssp"
    ssp.parent.mkdir()
    _slfm("export-ssp", "scenarios/paper_soft.toml", ssp)
    _slfm("run", ssp, "--out", WORK / "ssp_run")
    got["run exported paper_soft.ssp"] = _sha((WORK / "ssp_run" / "paper_soft.csv").read_bytes())
    sweep_dir = WORK / "sweep"
    sweep_dir.mkdir()
    _slfm("sweep", _sweep_files(sweep_dir), "--workers", 1, "--out", sweep_dir / "out")
    got["sweep table (no wall_time_s)"] = _sha(_table_without_wall_time(sweep_dir / "out" / "table.csv"))
    if study:
        _slfm("study", "--out", WORK / "study")
        got.update({f"study/{f}": _sha((WORK / "study" / f).read_bytes()) for f in STUDY_FILES})
    return got


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--study", action="store_true", help="also the files of `slfm study` (two more minutes)")
    ap.add_argument("--record", action="store_true", help="write the values to behaviour_hashes.json")
    args = ap.parse_args(argv)
    got = compute(study=args.study)
    recorded = json.loads(RECORDED.read_text()) if RECORDED.is_file() else {}
    if args.record:  # the values of what did not run are kept
        RECORDED.write_text(json.dumps(recorded | got, indent=1) + "\n")
        print(f"recorded {len(got)} hashes in {RECORDED.name}")
        return 0
    want = {k: v for k, v in recorded.items() if args.study or not k.startswith("study/")}
    bad = 0
    for key in sorted(set(want) | set(got)):
        same = want.get(key) == got.get(key)
        bad += not same
        print(f"{'same' if same else 'DIFFERENT':9} {key}: {got.get(key)}")
    print(f"{len(want) - bad} same, {bad} different")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
