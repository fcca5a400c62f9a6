"""Every shipped result, byte for byte: the sha256 of the CSV of ``slfm run scenarios/<s>.toml``
for the four scenarios, of ``slfm run scenarios/paper_soft.toml --native``, and (with
``--study``, several minutes) of the study's deterministic files (``slfm study``:
gamma_study.md, ablations.md, gamma.png), against the hashes in benchmarks/csv_sha256.txt.
Exit status 1 when one differs or is missing from the file.

    .venv/bin/python benchmarks/csv_identity.py [--study] [--record]

``--record`` writes the file from this tree's results (only when a result is meant to
change); hashes of the part not run are kept.
"""
from __future__ import annotations

import argparse
import hashlib
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# name in the file -> (arguments of `slfm run`, the CSV it writes under --out)
RUNS = {s: ([f"scenarios/{s}.toml"], f"{s}.csv") for s in ("free_motion", "paper_soft", "paper_stiff", "plant_pulse")}
RUNS["paper_soft --native"] = (["scenarios/paper_soft.toml", "--native"], "paper_soft.csv")
STUDY_FILES = ("gamma_study.md", "ablations.md", "gamma.png")  # the study's output but its timing line
REFERENCE = ROOT / "benchmarks" / "csv_sha256.txt"


def _slfm(*args: str) -> None:
    # the slfm of the interpreter running this script: its environment (PYTHONPATH too) decides the tree
    subprocess.run([str(Path(sys.executable).parent / "slfm"), *args], check=True, cwd=ROOT,
                   stdout=subprocess.DEVNULL)


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def run_hashes(out_dir: Path) -> dict[str, str]:
    got = {}
    for i, (name, (args, csv)) in enumerate(RUNS.items()):
        out = out_dir / str(i)
        _slfm("run", *args, "--quiet", "--out", str(out))
        got[name] = _sha256(out / csv)
    return got


def study_hashes(out_dir: Path) -> dict[str, str]:
    _slfm("study", "--quiet", "--out", str(out_dir))
    return {f"study/{f}": _sha256(out_dir / f) for f in STUDY_FILES}


def read_reference() -> dict[str, str]:
    ref = {}
    for line in REFERENCE.read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            digest, name = line.split(maxsplit=1)
            ref[name] = digest
    return ref


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--study", action="store_true", help="also run `slfm study` (several minutes)")
    ap.add_argument("--record", action="store_true", help="rewrite benchmarks/csv_sha256.txt from this tree")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="slfm_csv_") as td:
        got = run_hashes(Path(td) / "runs")
        if args.study:
            got.update(study_hashes(Path(td) / "study"))
    ref = read_reference()
    if args.record:
        ref.update(got)
        REFERENCE.write_text("# sha256 of shipped results (benchmarks/csv_identity.py): the CSV of `slfm run "
                             "scenarios/<name>.toml [--native]`, study/<file> of `slfm study`\n"
                             + "".join(f"{d}  {s}\n" for s, d in ref.items()))
        print(f"recorded {REFERENCE}")
        return 0
    bad = 0
    for s, d in got.items():
        same = ref.get(s) == d
        bad += not same
        print(f"  {s:24s} {d}  {'identical' if same else 'DIFFERS from ' + str(ref.get(s))}")
    print(f"{len(got) - bad} of {len(got)} results byte-identical to {REFERENCE.name}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
