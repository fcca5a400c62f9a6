"""The FMU-interface part of the bad-input catalogue (issue 12), for every FMU we ship.

Each case of tests/fmi_cases.py makes one call that breaks an FMI 2.0 rule
(an unknown value reference, a step size of zero, a call out of sequence, a
fixed parameter set after initialisation, foreign or crafted state bytes, a
wrong GUID, ...) and must get fmi2Error (NULL from fmi2Instantiate), one log
line that names the culprit, an instance that is unchanged and still usable
(the rules are refusals, not failures), and no crash.  The cases in FAILURES
make a valid call the block cannot carry out: the instance must then be in
FMI's error state as docs/fmi-rules.md describes it, and usable after fmi2Reset.  The cases run in one
subprocess per FMU, started again after a case that kills it, so a crash is
reported as that case's failure.  docs/fmi-rules.md lists the rules.
"""
from __future__ import annotations

import json
import pickle
import subprocess
import sys
import zipfile
from pathlib import Path
from xml.etree import ElementTree

import pytest
from conftest import FMU_DIR, fmu_file
from fmi_cases import CASE_NAMES, FAILURES, crafted_pickle
from native_support import native_models

from components.fmi.build import CATALOG

# every Python FMU and every native one: one set of rules (docs/fmi-rules.md)
MODELS = [f"{m}.fmu" for m in CATALOG] + [f"native/{m}.fmu" for m in native_models()]
RUNNER = Path(__file__).with_name("fmi_cases.py")


def _run_all(fmu: Path, marker_dir: Path) -> dict[str, dict]:
    """Every case's result; a case during which the process died is {"crashed": exit status}."""
    results: dict[str, dict] = {}
    first = 0
    while first < len(CASE_NAMES):
        p = subprocess.run([sys.executable, str(RUNNER), str(fmu), str(marker_dir), str(first)],
                           capture_output=True, text=True, timeout=300)
        started = None
        for line in p.stdout.splitlines():
            msg = json.loads(line)
            if "start" in msg:
                started = msg["start"]
            elif "case" in msg:
                results[msg["case"]] = msg
                started = None
        if "done" in p.stdout:
            break
        if started is None:
            raise RuntimeError(f"{fmu}: the case runner failed outside a case:\n{p.stderr[-2000:]}")
        results[CASE_NAMES[started]] = {"crashed": p.returncode, "stderr": p.stderr[-500:]}
        first = started + 1
    return results


@pytest.fixture(scope="session")
def catalogue(tmp_path_factory):
    fmu_file("FlexibleLinkPlant")  # builds every FMU if one is missing or stale
    done: dict[str, dict] = {}

    def results(model: str) -> tuple[dict, Path]:
        if model not in done:
            marker_dir = tmp_path_factory.mktemp("markers")
            done[model] = (_run_all(FMU_DIR / model, marker_dir), marker_dir)
        return done[model]

    return results


def _declares_model_exchange(fmu: Path) -> bool:
    with zipfile.ZipFile(fmu) as zf:
        return ElementTree.fromstring(zf.read("modelDescription.xml")).find("ModelExchange") is not None


@pytest.mark.parametrize("case", CASE_NAMES)
@pytest.mark.parametrize("model", MODELS)
def test_bad_call_is_refused_with_one_line_naming_the_culprit(catalogue, model, case):
    r = catalogue(model)[0][case]
    assert "crashed" not in r, f"{model}: {case} killed the host process (exit {r.get('crashed')}): {r.get('stderr')}"
    assert "setup_error" not in r, f"{model}: {case}: {r['setup_error']}"
    if case == "instantiate_model_exchange" and _declares_model_exchange(FMU_DIR / model):
        # the native plant also offers Model Exchange: there, that instantiation is a valid call
        assert r["status"] != "null" and not r["lines"], f"{model}: Model Exchange refused: {r['lines']}"
        return
    expected = "null" if case.startswith("instantiate_") else 3
    assert r["status"] == expected, f"{model}: {case} returned {r['status']}, expected {expected}; log: {r['lines']}"
    assert len(r["lines"]) == 1, f"{model}: {case}: expected one error line, got {r['lines']}"
    line = r["lines"][0]
    assert "\n" not in line and "Traceback" not in line, line
    assert any(c in line for c in r["culprit"]), f"{model}: {case}: {line!r} names none of {r['culprit']}"
    if r["unchanged"] is not None:
        assert r["unchanged"], f"{model}: {case}: the refused call changed the instance's values"
    if case in FAILURES:
        assert r["usable"], f"{model}: {case}: not failed as documented (silent refusals, gets, reset, a new run)"
    elif r["usable"] is not None:
        assert r["usable"], f"{model}: {case}: the instance refused a valid call afterwards"


def test_the_crafted_pickle_is_live(tmp_path):
    """The payload the cases feed to the FMUs does run under pickle: the test can fail."""
    marker = tmp_path / "live"
    pickle.loads(crafted_pickle(marker))  # noqa: S301 - our own payload, to show that it works
    assert marker.exists()


@pytest.mark.parametrize("model", MODELS)
def test_crafted_state_bytes_never_run(catalogue, model):
    """Raw and checksum-wrapped pickles whose unpickling creates a file: refused, no file."""
    results, marker_dir = catalogue(model)
    for case in ("deserialize_raw_pickle", "deserialize_wrapped_pickle"):
        assert "crashed" not in results[case], f"{model}: {case} killed the host"
        assert results[case]["status"] == 3, f"{model}: {case} accepted the bytes"
    assert not list(marker_dir.iterdir()), f"{model}: the crafted state ran: {list(marker_dir.iterdir())}"
