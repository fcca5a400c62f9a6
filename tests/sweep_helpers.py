"""Helpers of the sweep tests (the fixtures: sweep_support.py)."""
from __future__ import annotations

import csv
import io
import subprocess
import sys
from pathlib import Path

from orchestrator.sweep import load_design

ROOT = Path(__file__).resolve().parents[1]


def eight_runs(path: Path):
    """8 runs: Gamma 0.3 / 0.5, 4 Monte Carlo samples of EI (factor) and payload."""
    return load_design(path, grid=["ttarc.Gamma=0.3,0.5"], vary=["plant.EI*=uniform:0.8,1.2", "plant.m_p=uniform:0,0.05"],
                       samples=4, seed=5)


def table_without_wall(path: Path) -> list[list[str]]:
    rows = list(csv.reader(io.StringIO(path.read_text())))
    assert rows[0][-1] == "wall_time_s"
    return [r[:-1] for r in rows]


def slfm_command(*args) -> list[str]:
    return [sys.executable, "-m", "orchestrator.cli", *map(str, args)]


def slfm(*args, cwd=ROOT):
    return subprocess.run(slfm_command(*args), cwd=cwd, capture_output=True, text=True, timeout=300)
