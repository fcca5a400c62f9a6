"""Name and unit mapping of swapped blocks (components.<c>.map, docs/scenarios.md):
a "vendor" FMU with other names and degrees replaces one of ours, and the
results equal the reference after conversion."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from orch_helpers import write_scenario

from orchestrator.api import check_scenario, run_scenario
from orchestrator.scenario import ScenarioError

ROOT = Path(__file__).resolve().parents[1]
DEG = math.pi / 180.0


def build_vendor_fmus(dest: Path) -> dict[str, Path]:
    """Gain, Integrator and VendorGain, built in a child process: once a
    pythonfmu FMU has run in this process, ``import pythonfmu`` is the FMU's
    embedded copy (without the export library), so an in-process build fails."""
    import subprocess
    import sys

    models = ["Gain", "Integrator", "VendorGain"]
    code = ("import sys; from pathlib import Path; from components.fmi.build import build_all; "
            "from components.testing import CATALOG; "
            "build_all(Path(sys.argv[1]), sys.argv[2:], catalog=dict(CATALOG, VendorGain='testing.blocks'))")
    subprocess.run([sys.executable, "-c", code, str(dest), *models], cwd=ROOT, check=True)
    return {m: dest / f"{m}.fmu" for m in models}


@pytest.fixture(scope="module")
def fmus(tmp_path_factory) -> dict[str, Path]:
    return build_vendor_fmus(tmp_path_factory.mktemp("map_fmus"))


TABLE = """
[experiment]
stop = 0.01
step = 0.001
ordering = "{ordering}"

[components.g]
fmu = "@{model}@"
parameters = {{ k = 2.0 }}
{map}

[sources]
"g.u" = {{ type = "table", times = [0.0, 0.003, 0.006], values = [0.1, -0.2, 0.3] }}

[record]
variables = ["g.y", "g.u"]
"""

DEG_MAP = """
[components.g.map]
u = { name = "u_deg", unit = "deg" }
y = { name = "y_deg", unit = "deg" }
k = "gain"
"""


@pytest.mark.parametrize("ordering", ["gauss-seidel", "jacobi"])
def test_vendor_in_degrees_equals_reference(tmp_path, fmus, ordering):
    ref = run_scenario(write_scenario(tmp_path, fmus, TABLE.format(ordering=ordering, model="Gain", map=""), "ref.toml"))
    ven = run_scenario(write_scenario(tmp_path, fmus, TABLE.format(ordering=ordering, model="VendorGain", map=DEG_MAP),
                                      "ven.toml"))
    assert ref.status == ven.status == "ok"
    assert ven.data.dtype.names == ref.data.dtype.names == ("time", "g.y", "g.u")
    for col in ("g.y", "g.u"):
        assert np.max(np.abs(ven.data[col] - ref.data[col])) < 1e-12
    assert abs(ven.data["g.y"][-1] - 0.6) < 1e-12
    # the FMU itself worked in degrees
    assert ven.meta["components"]["g"]["parameters"]["k"] == 2.0


LINEAR = """
[experiment]
stop = 0.01
step = 0.001

[components.integ]
fmu = "@Integrator@"
parameters = { y0 = 0.1 }

[components.g]
fmu = "@VendorGain@"
parameters = { k = 3.0, bias = "2 deg" }

[components.g.map]
u = { name = "u_deg", factor = 2.0, offset = 0.5 }     # contract = 2*fmu + 0.5
y = { name = "y_deg", factor = 0.25, offset = -1.0 }
k = "gain"
bias = { name = "bias_deg", unit = "deg" }

[components.g2]
fmu = "@Gain@"

[sources]
"integ.u" = 0.5

[[connections]]
from = "integ.y"
to = "g.u"

[[connections]]
from = "g.y"
to = "g2.u"

[record]
variables = ["integ.y", "g.*", "g.u", "g2.y"]
"""


def test_linear_map_through_connections(tmp_path, fmus):
    res = run_scenario(write_scenario(tmp_path, fmus, LINEAR))
    assert res.status == "ok", res.error
    d = res.data
    assert d.dtype.names == ("time", "integ.y", "g.y", "g.n_steps", "g.u", "g2.y")
    fmu_u = (d["integ.y"] - 0.5) / 2.0
    expect = 0.25 * (3.0 * fmu_u + 2.0) - 1.0
    assert np.max(np.abs(d["g.y"] - expect)) < 1e-12
    assert np.max(np.abs(d["g2.y"] - d["g.y"])) < 1e-12   # g2 receives the contract value
    assert np.array_equal(d["g.u"], d["integ.y"])
    assert d["g.n_steps"][-1] == 10                         # an Integer output mapped by name only
    assert abs(res.meta["components"]["g"]["parameters"]["bias"] - 2 * DEG) < 1e-15


@pytest.mark.parametrize("ordering", ["gauss-seidel", "jacobi"])
def test_mapped_values_are_the_same_bytes_on_the_direct_path(tmp_path, fmus, ordering, monkeypatch):
    """The master's direct path to the Python FMUs (orchestrator/direct_calls.py) moves mapped
    inputs and outputs, and an Integer output read through FMI beside them, as the FMI path does."""
    from orchestrator import algorithm

    text = LINEAR.replace("stop = 0.01", f'stop = 0.01\nordering = "{ordering}"')
    sc = write_scenario(tmp_path, fmus, text)
    original, direct = algorithm._compile, []

    def spy(plan, slaves, exp):
        kernel = original(plan, slaves, exp)
        direct.extend(n for n, sl in slaves.items() if sl.direct is not None)
        return kernel

    monkeypatch.setattr(algorithm, "_compile", spy)
    for switch in ("0", "1"):
        monkeypatch.setenv("SLFM_DIRECT_CALLS", switch)
        assert run_scenario(sc, out_dir=tmp_path / switch).status == "ok"
    assert sorted(direct) == ["g", "g2", "integ"]  # all three on the second run only
    assert (tmp_path / "0" / "scenario.csv").read_bytes() == (tmp_path / "1" / "scenario.csv").read_bytes()


def test_kernel_has_one_multiply_add_per_mapped_value(tmp_path, fmus):
    from orchestrator.algorithm import Plan, _compile
    from orchestrator.connections import Bus
    from orchestrator.interface import wire

    w = wire(__import__("orchestrator.scenario_file", fromlist=["load_scenario"]).load_scenario(
        write_scenario(tmp_path, fmus, LINEAR)))
    bus = Bus(w)

    from orchestrator.run_observers import Recorder
    from orchestrator.slave import Slave

    class _S(Slave):
        def __init__(self):  # no FMU: the kernel's text is all this test reads
            self.c = self.setReal = self.getReal = self.setRealRaw = self.getRealRaw = None
            self.doStep = self.doStepRaw = None
            self.setInteger = self.getInteger = self.setBoolean = self.getBoolean = None

    rec = Recorder([], bus.record_slots, w.scenario.experiment.n_steps, 1)
    env: dict = {}
    stages = bus.stages(env)
    plan = Plan(stages, bus.source_lines(env) + rec.kernel_lines(bus.out, env), env, first_row=None, explain=None)
    src = _compile(plan, {n: _S() for n in w.order}, w.scenario.experiment).source
    assert "/ 2.0" in src and "- 0.5" in src and "* 0.25 + -1.0" in src
    assert "map" not in src  # no lookups per step


def test_start_value_on_mapped_input(tmp_path, fmus):
    text = TABLE.format(ordering="jacobi", model="VendorGain", map=DEG_MAP).replace(
        '"g.u" = { type = "table", times = [0.0, 0.003, 0.006], values = [0.1, -0.2, 0.3] }', "")
    text = text.replace("parameters = { k = 2.0 }", 'parameters = { k = 2.0 }\nstart = { u = "10 deg" }')
    res = run_scenario(write_scenario(tmp_path, fmus, text))
    assert res.status == "ok", res.error
    assert np.allclose(res.data["g.u"], 10 * DEG, rtol=0, atol=1e-15)
    assert np.allclose(res.data["g.y"], 20 * DEG, rtol=0, atol=1e-14)


def test_map_file_override(tmp_path, fmus):
    """--map g=file.toml: swap a block in by --fmu without editing the scenario."""
    mapfile = tmp_path / "vendor_map.toml"
    mapfile.write_text(DEG_MAP.replace("[components.g.map]", ""))
    ref = run_scenario(write_scenario(tmp_path, fmus, TABLE.format(ordering="jacobi", model="Gain", map="")))
    ven = run_scenario(ref.meta["scenario"]["path"], fmu={"g": str(fmus["VendorGain"])},
                       overrides={"map": {"g": str(mapfile)}})
    assert np.max(np.abs(ven.data["g.y"] - ref.data["g.y"])) < 1e-12
    from orchestrator.cli import main

    assert main(["check", ref.meta["scenario"]["path"], "--fmu", f"g={fmus['VendorGain']}",
                 "--map", f"g={mapfile}", "--quiet"]) == 0


def test_plant_pulse_recorded_through_a_map(tmp_path):
    """The real plant, its hub angle recorded in degrees-per-contract through a
    linear map, and its voltage input through a renaming: the same run."""
    text = (ROOT / "scenarios/plant_pulse.toml").read_text()
    text = text.replace('"../fmus/', f'"{ROOT}/fmus/')
    ref = run_scenario(write_scenario(tmp_path, {}, text, "ref.toml"))
    mapped = text.replace("[sources]", '[components.plant.map]\ntheta_deg = { name = "theta", factor = 57.29577951308232 }\n\n[sources]')
    mapped = mapped.replace('variables = ["plant.*", "plant.u"]', 'variables = ["plant.theta_deg", "plant.u", "plant.*"]')
    res = run_scenario(write_scenario(tmp_path, {}, mapped, "mapped.toml"))
    assert res.status == "ok", res.error
    assert "plant.theta" not in res.data.dtype.names
    assert np.max(np.abs(res.data["plant.theta_deg"] - ref.data["plant.theta"] * 57.29577951308232)) == 0.0
    for col in ref.data.dtype.names:
        if col not in ("plant.theta",):
            assert np.array_equal(res.data[col], ref.data[col]), col


@pytest.mark.parametrize("map_text, key, problem", [
    ('u = { name = "u_dg", unit = "deg" }', "components.g.map.u.name", "has no variable 'u_dg'; did you mean 'u_deg'"),
    ('u = { name = "u_deg", unit = "dg" }', "components.g.map.u.unit", "unknown unit; did you mean 'deg'"),
    ('u = { name = "u_deg", unit = "mrad" }', "components.g.map.u.unit", "declares u_deg in 'deg', not 'mrad'"),
    ('u = { name = "u_deg", unit = "deg", factor = 2.0 }', "components.g.map.u.unit", "either a unit or factor/offset"),
    ('u = { name = "u_deg", factor = 0.0 }', "components.g.map.u.factor", "must not be 0"),
    ('u = { name = "u_deg", scale = 2.0 }', "components.g.map.u.scale", "unknown key"),
    ('x = "u_deg"', "components.g.map.x", "never uses g.x"),
    ('u = { name = "mode_in", factor = 2.0 }', "components.g.map.u", "mode_in is Integer"),
    ('u = "u_deg"\nv = "u_deg"', "components.g.map.v.name", "already mapped"),
])
def test_map_errors(tmp_path, fmus, map_text, key, problem):
    text = TABLE.format(ordering="jacobi", model="VendorGain", map=f"[components.g.map]\nk = \"gain\"\n{map_text}\n")
    p = write_scenario(tmp_path, fmus, text)
    with pytest.raises(ScenarioError) as ei:
        check_scenario(p)
    msg = str(ei.value)
    assert ei.value.key == key, msg
    assert problem in msg, msg
    assert "\n" not in msg and msg.startswith(str(p))


def test_fmu_name_of_a_mapped_variable_is_gone(tmp_path, fmus):
    text = TABLE.format(ordering="jacobi", model="VendorGain", map=DEG_MAP).replace('"g.y", "g.u"', '"g.y", "g.y_deg"')
    with pytest.raises(ScenarioError, match=r"record.variables\[1\] = 'g.y_deg': component g .* has no variable 'y_deg'"):
        check_scenario(write_scenario(tmp_path, fmus, text))


def test_unit_check_applies_after_mapping(tmp_path, fmus):
    """The mapped input is in rad (the SI unit of its map's deg): an Integrator's '1' does not fit."""
    text = LINEAR.replace('u = { name = "u_deg", factor = 2.0, offset = 0.5 }     # contract = 2*fmu + 0.5',
                          'u = { name = "u_deg", unit = "deg" }')
    with pytest.raises(ScenarioError) as ei:
        check_scenario(write_scenario(tmp_path, fmus, text))
    assert ei.value.key == "connections[0].to"
    assert "unit mismatch: integ.y is in '1' but g.u is in 'rad'" in str(ei.value)


def test_map_recorded_in_metadata(tmp_path, fmus):
    res = run_scenario(write_scenario(tmp_path, fmus, LINEAR))
    assert res.meta["components"]["g"]["map"]["u"] == {"fmu_name": "u_deg", "factor": 2.0, "offset": 0.5}
    assert res.meta["components"]["g"]["map"]["bias"]["factor"] == DEG
