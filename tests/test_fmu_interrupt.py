"""Ctrl-C during a run of the Python FMUs (issue 12, root cause 6).

A real SIGINT to the process group of ``slfm run`` (as a terminal sends it)
while the five Python FMUs step: exit status 130, the one line
"slfm: interrupted", and the rows computed so far in the result files,
every time.  Before the fix, the interrupt met the FMUs' Python code and came
back as "fmi2DoStep returned fmi2Fatal ... KeyboardInterrupt" and exit 1.
The signal goes at a random moment in the stepping: the progress bar
appears once the run has stepped for two seconds (observers.ProgressBar),
and the test waits for it, then up to another half second.  The five trials
run side by side: their waits are most of the test's time.
"""
from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import ROOT, fmu_file
from orch_helpers import paper_soft_copy, write_scenario

from orchestrator.cli import main

pytest_plugins = ("orch_support",)  # the test_fmus fixture

TRIALS = 5


@pytest.fixture(scope="module")
def long_soft(tmp_path_factory) -> Path:
    """paper_soft over 60 s (the stepping outlasts the signal on any machine)."""
    fmu_file("FlexibleLinkPlant")
    return paper_soft_copy(tmp_path_factory.mktemp("interrupt"), 60.0)


def _start(scenario: Path, out: Path) -> subprocess.Popen:
    args = [sys.executable, "-m", "orchestrator.cli", "run", str(scenario), "--out", str(out)]
    # a background job starts with SIGINT ignored, and Python keeps it so: restore it
    return subprocess.Popen(args, cwd=ROOT, stderr=subprocess.PIPE,
                            preexec_fn=lambda: (os.setsid(), signal.signal(signal.SIGINT, signal.SIG_DFL)))


def _interrupt(p: subprocess.Popen, extra_delay: float):
    try:
        first = p.stderr.read(1)  # the progress bar: two seconds into the stepping
        assert first, "the run ended before its progress bar appeared"
        time.sleep(extra_delay)
        try:
            os.killpg(p.pid, signal.SIGINT)
        except ProcessLookupError:  # it ended by itself: the assertions say how
            pass
        rest = p.communicate(timeout=120)[1]
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    return p.returncode, (first + rest).decode("utf-8", "replace")


def test_ctrl_c_exits_130_with_the_rows_so_far_every_time(long_soft, tmp_path):
    """The trials run side by side (each waits two seconds for its progress bar, most of
    this test's time): all processes are started first, from this thread, then one
    thread a trial waits for its bar, its own random delay, and sends its signal."""
    from concurrent.futures import ThreadPoolExecutor

    rng = random.Random(12)
    delays = [rng.uniform(0.0, 0.5) for _ in range(TRIALS)]
    procs = [_start(long_soft, tmp_path / f"trial{trial}") for trial in range(TRIALS)]
    with ThreadPoolExecutor(TRIALS) as pool:
        outcomes = list(pool.map(_interrupt, procs, delays))
    for trial, (rc, err) in enumerate(outcomes):
        out = tmp_path / f"trial{trial}"
        lines = [ln.strip() for ln in err.replace("\r", "\n").splitlines() if ln.strip()]
        assert rc == 130, f"trial {trial}: exit {rc}: {err[-600:]}"
        assert lines[-1] == "slfm: interrupted", f"trial {trial}: {lines[-3:]}"
        assert "Traceback" not in err and "fmi2" not in err, err[-600:]
        meta = json.loads((out / f"{long_soft.stem}.json").read_text())
        assert meta["status"] == "failed" and meta["error"].startswith("interrupted at t = "), meta["error"]
        n_steps = meta["experiment"]["steps_done"]
        assert 1000 <= n_steps < meta["experiment"]["n_steps"], n_steps
        rows = (out / f"{long_soft.stem}.csv").read_text().count("\n") - 1
        assert rows == meta["rows"] == n_steps + 1, (rows, meta["rows"], n_steps)
        assert not any(meta["fmu_log"].values()), meta["fmu_log"]  # the FMUs saw no interrupt


IN_BLOCK = """
[experiment]
stop = 0.01
step = 0.001

[components.integ]
fmu = "@Integrator@"

[components.f]
fmu = "@FaultInjector@"
parameters = { t_fail = 0.005, mode = 5 }

[sources]
"integ.u" = 1.0

[[connections]]
from = "integ.y"
to = "f.u"
"""


def test_a_keyboard_interrupt_inside_a_block_reaches_the_master_as_ctrl_c(tmp_path, test_fmus, capsys):
    """A KeyboardInterrupt that does reach a block's code (FaultInjector mode 5 raises one
    at 5 ms): the FMU reports it, the loader hands it to the master, which stops as on Ctrl-C."""
    out = tmp_path / "o"
    rc = main(["run", str(write_scenario(tmp_path, test_fmus, IN_BLOCK)), "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 130 and err == "slfm: interrupted\n", (rc, err)
    meta = json.loads((out / "scenario.json").read_text())
    assert meta["status"] == "failed" and meta["error"].startswith("interrupted at t = "), meta["error"]
    assert any("interrupted (KeyboardInterrupt)" in m for m in meta["fmu_log"]["f"]), meta["fmu_log"]
