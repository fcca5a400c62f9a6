"""Every scenario's CSV, byte for byte: sha256 of the CSV of ``slfm run scenarios/<s>.toml``
for the four scenarios, against the hashes recorded in benchmarks/csv_sha256.txt (written
by the tree before the speed work of issue 15).  Exit status 1 when one differs.

    .venv/bin/python benchmarks/csv_identity.py [--record]

``--record`` rewrites the file from this tree (only when a result is meant to change).
"""
from __future__ import annotations

import argparse
import hashlib
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ("free_motion", "paper_soft", "paper_stiff", "plant_pulse")
REFERENCE = ROOT / "benchmarks" / "csv_sha256.txt"


def csv_hashes(out_dir: Path) -> dict[str, str]:
    got = {}
    for s in SCENARIOS:
        out = out_dir / s
        subprocess.run([str(ROOT / ".venv" / "bin" / "slfm"), "run", str(ROOT / "scenarios" / f"{s}.toml"),
                        "--quiet", "--out", str(out)], check=True)
        got[s] = hashlib.sha256((out / f"{s}.csv").read_bytes()).hexdigest()
    return got


def read_reference() -> dict[str, str]:
    ref = {}
    for line in REFERENCE.read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            digest, name = line.split()
            ref[name] = digest
    return ref


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--record", action="store_true", help="rewrite benchmarks/csv_sha256.txt from this tree")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="slfm_csv_") as td:
        got = csv_hashes(Path(td))
    if args.record:
        REFERENCE.write_text("# sha256 of the CSV of `slfm run scenarios/<name>.toml` (benchmarks/csv_identity.py)\n"
                             + "".join(f"{d}  {s}\n" for s, d in got.items()))
        print(f"recorded {REFERENCE}")
        return 0
    ref = read_reference()
    bad = 0
    for s, d in got.items():
        same = ref.get(s) == d
        bad += not same
        print(f"  {s:12s} {d}  {'identical' if same else 'DIFFERS from ' + str(ref.get(s))}")
    print(f"{len(got) - bad} of {len(got)} CSVs byte-identical to {REFERENCE.name}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
