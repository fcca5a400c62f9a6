"""The master's direct path to our own Python FMUs (orchestrator/direct_calls.py) against
the FMI path (``SLFM_DIRECT_CALLS=0``): the same result bytes, the same failure reports and
FMU logs, and the same state afterwards as a later FMI call sees it."""
from __future__ import annotations

import ctypes
import gc
import json
import os
from contextlib import contextmanager
from pathlib import Path
from unittest import mock

import pytest
from conftest import ROOT, fmu_file
from orch_helpers import FAULT, paper_soft_copy, write_scenario

from orchestrator import algorithm, direct_calls
from orchestrator.api import run_scenario
from orchestrator.slave_pool import FreshSlaves, ReusedSlaves

pytest_plugins = ("orch_support",)  # the test_fmus fixture



@contextmanager
def _path(direct: bool):
    """The direct path on or off; yields the names of the components that ran on it."""
    used, original = [], algorithm._compile

    def spy(plan, slaves, exp):
        kernel = original(plan, slaves, exp)
        used.extend(n for n, s in slaves.items() if s.direct is not None)
        return kernel

    with mock.patch.dict(os.environ, {direct_calls.SWITCH: "1" if direct else "0"}), \
            mock.patch.object(algorithm, "_compile", spy):
        yield used


def _both(run):
    """``run(out_dir)`` on the FMI path, then on the direct path: (result, components direct) each."""
    got = []
    for direct in (False, True):
        with _path(direct) as used:
            got.append((run(direct), list(used)))
    return got


@pytest.fixture(scope="module")
def short_soft(tmp_path_factory) -> Path:
    """paper_soft over 0.3 s."""
    fmu_file("FlexibleLinkPlant")
    return paper_soft_copy(tmp_path_factory.mktemp("direct"), 0.3)


FIVE = ["ttarc", "plant", "obs", "traj", "imp"]


@pytest.mark.parametrize("ordering", ["gauss-seidel", "jacobi"])
def test_both_paths_write_the_same_bytes(short_soft, tmp_path, ordering):
    sc = short_soft
    if ordering == "jacobi":
        sc = tmp_path / "jacobi.toml"
        sc.write_text(short_soft.read_text().replace('ordering = "gauss-seidel"', 'ordering = "jacobi"'))
    (fmi, none), (direct, five) = _both(lambda d: run_scenario(sc, out_dir=tmp_path / str(d)))
    assert none == [] and sorted(five) == sorted(FIVE)
    assert fmi.status == direct.status == "ok"
    csv = (tmp_path / "False" / f"{sc.stem}.csv").read_bytes()
    assert csv == (tmp_path / "True" / f"{sc.stem}.csv").read_bytes() and csv.count(b"\n") == 302
    assert fmi.meta["fmu_log"] == direct.meta["fmu_log"] and fmi.meta["components"] == direct.meta["components"]


def test_a_native_fmu_keeps_the_fmi_path_beside_direct_ones(short_soft, tmp_path):
    native = {"plant": str(ROOT / "fmus" / "native" / "FlexibleLinkPlant.fmu")}
    (fmi, _), (direct, used) = _both(lambda d: run_scenario(short_soft, out_dir=tmp_path / str(d), fmu=native))
    assert sorted(used) == sorted(set(FIVE) - {"plant"})
    csv = f"{short_soft.stem}.csv"
    assert (tmp_path / "False" / csv).read_bytes() == (tmp_path / "True" / csv).read_bytes()


def _block(model: str, instance: str):
    gc.collect()
    return next(o for o in gc.get_objects()
                if type(o).__name__ == model and getattr(o, "instance_name", None) == instance)


@contextmanager
def _patched(model: str, instance: str, attr: str, make):
    """``make(obj)`` set as the block object's ``attr`` before the kernel is built (the object
    exists only once the run has instantiated it)."""
    original = algorithm._compile

    def compile_patched(plan, slaves, exp):
        obj = _block(model, instance)
        setattr(obj, attr, make(obj))
        return original(plan, slaves, exp)

    algorithm._compile = compile_patched
    try:
        yield
    finally:
        algorithm._compile = original


def _declining(obj):
    step = type(obj).do_step.__get__(obj)
    return lambda t, h: False if t >= 0.0045 else step(t, h)  # declines the step to 5 ms, nothing flagged


def _escaping(obj):
    step = type(obj).do_step.__get__(obj)

    def do_step(t, h):
        if t >= 0.0045:
            raise RuntimeError("boom 100% in do_step")  # what the base never lets out
        return step(t, h)
    return do_step


def _warning(obj):
    from pythonfmu.enums import Fmi2Status

    step = type(obj).step.__get__(obj)

    def warned(t, h):
        if 0.0025 < t < 0.0035:
            obj.log("at 3 ms: 100% of the warnings reach the master", Fmi2Status.warning)
            obj.log("a debug line the host's filter drops", Fmi2Status.ok)
        step(t, h)
    return warned


FAULTS = {  # how the FaultInjector fails: (mode, patched attribute and its maker)
    "exception in the block (fmi2Error)": (1, None),
    "NaN output": (2, None),
    "infinite output, then a refused input downstream": (3, None),
    "declined step (fmi2Discard)": (0, ("do_step", _declining)),
    "exception escaping the block": (0, ("do_step", _escaping)),
    "a warning logged during a step": (0, ("step", _warning)),
}


@pytest.mark.parametrize("ordering", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("fault", sorted(FAULTS))
def test_the_same_fault_gives_the_same_report_on_both_paths(tmp_path, test_fmus, fault, ordering):
    mode, patch = FAULTS[fault]
    sc = write_scenario(tmp_path, test_fmus, FAULT.format(ordering=ordering, mode=mode))

    def run(direct):
        if patch is None:
            return run_scenario(sc, out_dir=tmp_path / str(direct))
        with _patched("FaultInjector", "f", *patch):
            return run_scenario(sc, out_dir=tmp_path / str(direct))

    (fmi, _), (direct, used) = _both(run)
    assert sorted(used) == ["f", "g", "integ"]
    assert fmi.error == direct.error and fmi.status == direct.status
    assert fmi.meta["fmu_log"] == direct.meta["fmu_log"]
    assert fmi.meta["experiment"] == direct.meta["experiment"] and fmi.meta["rows"] == direct.meta["rows"]
    assert (tmp_path / "False" / "scenario.csv").read_bytes() == (tmp_path / "True" / "scenario.csv").read_bytes()
    expected = {"exception in the block (fmi2Error)": "fmi2DoStep returned fmi2Error",
                "NaN output": "output y = nan",
                "infinite output, then a refused input downstream": "output y = inf",
                "declined step (fmi2Discard)": "fmi2DoStep returned fmi2Discard",
                "exception escaping the block": "the block raised RuntimeError('boom 100% in do_step')",
                "a warning logged during a step": None}[fault]
    if expected is None:
        assert direct.status == "ok"
        assert direct.meta["fmu_log"]["f"] == ["[warning] at 3 ms: 100% of the warnings reach the master"]
    else:
        assert direct.status == "failed" and expected in direct.error, direct.error


def _ctrl_c_inside(obj):
    import signal

    step = type(obj).step.__get__(obj)

    def interrupted(t, h):
        if 0.0025 < t < 0.0035:
            signal.raise_signal(signal.SIGINT)  # a Ctrl-C while the block's own code runs
        step(t, h)
    return interrupted


def test_a_ctrl_c_during_a_block_reaches_the_master_only(tmp_path, test_fmus):
    """Held while the block runs (the loader's guard, or HeldInterrupts on the direct path):
    the block never sees a KeyboardInterrupt, the master stops as on Ctrl-C."""
    sc = write_scenario(tmp_path, test_fmus, FAULT.format(ordering="gauss-seidel", mode=0))
    metas = []
    for direct in (False, True):
        with _path(direct) as used, _patched("FaultInjector", "f", "step", _ctrl_c_inside):
            with pytest.raises(KeyboardInterrupt):
                run_scenario(sc, out_dir=tmp_path / str(direct))
        assert len(used) == (3 if direct else 0)
        metas.append(json.loads((tmp_path / str(direct) / "scenario.json").read_text()))
    for meta in metas:
        assert meta["status"] == "failed" and meta["error"] == "interrupted at t = 0.0 s", meta["error"]
        assert not any(meta["fmu_log"].values()), meta["fmu_log"]  # no block saw the interrupt
    assert (tmp_path / "False" / "scenario.csv").read_bytes() == (tmp_path / "True" / "scenario.csv").read_bytes()


class _Kept(FreshSlaves):
    """Instances kept as the run leaves them, for FMI calls after it."""

    def __init__(self):
        self.slaves = []

    def release(self, s):
        self.slaves.append(s)


def _after_the_run(s) -> tuple:
    """What a later FMI call sees: the status inquiries the loader answers, the FMU state."""
    dll, real, boolean = s.fmu.dll, ctypes.c_double(), ctypes.c_int(7)
    st = (dll.fmi2GetRealStatus(s.c, 2, ctypes.byref(real)),  # fmi2LastSuccessfulTime
          dll.fmi2GetBooleanStatus(s.c, 3, ctypes.byref(boolean)))  # fmi2Terminated
    state = s.fmu.getFMUstate()
    data = bytes(s.fmu.serializeFMUstate(state))
    s.fmu.freeFMUstate(state)
    return s.name, st, repr(real.value), boolean.value, data, list(s.log)


@pytest.mark.parametrize("mode", [0, 1])
def test_a_later_fmi_call_sees_the_same_instance(tmp_path, test_fmus, mode):
    sc = write_scenario(tmp_path, test_fmus, FAULT.format(ordering="gauss-seidel", mode=mode))
    seen = []
    for direct in (False, True):
        pool = _Kept()
        with _path(direct) as used:
            r = run_scenario(sc, slaves_from=pool)
        try:
            assert r.status == ("ok" if mode == 0 else "failed") and len(used) == (3 if direct else 0)
            seen.append(sorted(_after_the_run(s) for s in pool.slaves))
        finally:
            for s in pool.slaves:
                s.close()
    assert seen[0] == seen[1]
    times = {name: t for name, _, t, _, _, _ in seen[1]}

    def t(k):  # the grid's t_k, as the kernel computes it
        return 0.0 + k * 0.001
    if mode == 1:  # f declined the step to 5 ms; g, after it in the order, did not take that step
        assert times == {"integ": repr(t(4) + 0.001), "f": repr(t(4)), "g": repr(t(3) + 0.001)}
    else:
        assert times == {n: repr(t(9) + 0.001) for n in ("integ", "f", "g")}


def test_recycled_instances_take_the_direct_path_again(short_soft, tmp_path):
    with _path(False):
        reference = run_scenario(short_soft, out_dir=tmp_path / "fmi")
    pool = ReusedSlaves("reset")
    try:
        for run in range(2):
            with _path(True) as used:
                r = run_scenario(short_soft, out_dir=tmp_path / str(run), slaves_from=pool)
            assert r.status == reference.status == "ok" and sorted(used) == sorted(FIVE)
            assert (tmp_path / str(run) / f"{short_soft.stem}.csv").read_bytes() == \
                (tmp_path / "fmi" / f"{short_soft.stem}.csv").read_bytes()
        assert pool.reused == 5
    finally:
        pool.close()


def test_the_object_is_handed_only_to_its_own_interpreter_holding_the_gil():
    from orchestrator.slave import Extracted, Slave

    path = fmu_file("Impedance")
    from fmpy import read_model_description

    md = read_model_description(str(path))

    class Info:
        guid, model_identifier = md.guid, md.coSimulation.modelIdentifier

    s = Slave("handle", Info, Extracted().get(path))
    s.instantiate()
    try:
        entry = ctypes.cast(s.fmu.dll.slfm_py_direct, ctypes.c_void_p).value
        lt, sw = ctypes.POINTER(ctypes.c_double)(), ctypes.POINTER(ctypes.c_int)()
        ours = direct_calls._host_gil_ensure()
        with_gil = direct_calls._PROTO(entry)
        address = with_gil(s.c, ours, ctypes.byref(lt), ctypes.byref(sw))
        obj = ctypes.cast(address, ctypes.py_object).value
        assert type(obj).__name__ == "Impedance" and obj.instance_name == "handle" and lt and sw
        assert with_gil(s.c, ours + 16, ctypes.byref(lt), ctypes.byref(sw)) is None  # another interpreter's API
        without_gil = ctypes.CFUNCTYPE(ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p,
                                       ctypes.c_void_p)(entry)
        assert without_gil(s.c, ours, None, None) is None  # a caller that released the GIL: refused
        # not in step mode yet: the object itself declines its fixed lists, the kernel calls the methods
        assert obj.direct_names([], []) is None
        obj._error_flag[0] = 1
        assert with_gil(s.c, ours, ctypes.byref(lt), ctypes.byref(sw)) is None  # a failed instance
        obj._error_flag[0] = 0
        del obj
    finally:
        s.close()
    native = fmu_file("FlexibleLinkPlant").parent / "native" / "FlexibleLinkPlant.fmu"
    from fmpy import extract

    d = extract(str(native))
    lib = next(Path(d, "binaries", "linux64").glob("*.so"))
    assert not hasattr(ctypes.CDLL(str(lib)), "slfm_py_direct")  # a native FMU: the FMI path


def test_the_switch_is_documented():
    doc = (ROOT / "docs" / "orchestrator.md").read_text()
    assert f"{direct_calls.SWITCH}=0" in doc


def test_every_call_through_pythonfmu_means_no_direct_path(tmp_path, test_fmus, monkeypatch):
    monkeypatch.setenv("SLFM_PYTHONFMU_CALLS", "1")  # the loader registers no object (loader.c)
    sc = write_scenario(tmp_path, test_fmus, FAULT.format(ordering="gauss-seidel", mode=1))
    with _path(True) as used:
        r = run_scenario(sc)
    assert used == [] and r.status == "failed" and "injected fault" in r.error
