"""benchmarks/block_instructions.py outside valgrind: its replay of paper_soft's recorded
inputs gives every block's recorded outputs bit for bit, and notices when it does not."""
from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "benchmarks" / "block_instructions.py"
STEPS = 5


def _script():
    spec = importlib.util.spec_from_file_location("block_instructions", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="session")
def recording(tmp_path_factory):
    bi = _script()
    path = tmp_path_factory.mktemp("block_instructions") / "paper_soft.npz"
    bi.record(bi.WARM_UP + STEPS, path)
    return bi, path


@pytest.mark.parametrize("block", ["plant", "obs", "ttarc", "imp", "traj"])
def test_replay_gives_the_recorded_outputs(recording, block, capsys):
    bi, path = recording
    bi.replay(block, path, STEPS, None)
    assert capsys.readouterr().out.startswith("outputs sha256 ")


def test_replay_with_inputs_a_step_late_is_refused(recording, tmp_path):
    # the TTARC steps first in paper_soft's round: its inputs are the values recorded at t_k
    bi, path = recording
    data = dict(np.load(path))
    data["ttarc.in"] = np.vstack([data["ttarc.in"][1:], data["ttarc.in"][-1:]])
    late = tmp_path / "late.npz"
    np.savez(late, **data)
    with pytest.raises(SystemExit, match="ttarc: the replay's outputs differ"):
        bi.replay("ttarc", late, STEPS, None)


def test_without_valgrind_one_line_and_exit_2(tmp_path):
    r = subprocess.run([sys.executable, str(SCRIPT), "--blocks", "traj"], capture_output=True, text=True,
                       env={**os.environ, "PATH": str(tmp_path)}, check=False)
    assert r.returncode == 2
    assert r.stderr == "block_instructions.py: valgrind is not installed (Debian: apt-get install valgrind)\n"
