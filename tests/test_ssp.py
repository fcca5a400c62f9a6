"""SSP 1.0 export and import (orchestrator/ssp/), and the cross-check with
fmpy's own SSP master (docs/orchestrator.md, "SSP")."""
from __future__ import annotations

import json
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
from lxml import etree
from orch_helpers import write_scenario
from ssp_fmpy import fmpy_simulate

from orchestrator.api import run_scenario
from orchestrator.scenario import ScenarioError
from orchestrator.ssp import ANNOTATION, NS, export_ssp, read_ssp

ROOT = Path(__file__).resolve().parents[1]
SCHEMA = Path(fmpy.__file__).parent / "ssp" / "schema"
PAPER = ROOT / "scenarios" / "paper_soft.toml"


@pytest.fixture(scope="module")
def paper_ssp(tmp_path_factory) -> Path:
    return export_ssp(PAPER, tmp_path_factory.mktemp("ssp") / "paper_soft.ssp")


def _ssd(ssp: Path) -> etree._Element:
    with zipfile.ZipFile(ssp) as zf:
        return etree.fromstring(zf.read("SystemStructure.ssd"))


def test_export_is_valid_ssp_1_0(paper_ssp):
    root = _ssd(paper_ssp)
    ssd_schema = etree.XMLSchema(file=str(SCHEMA / "SystemStructureDescription.xsd"))
    assert ssd_schema.validate(root), ssd_schema.error_log
    # the ssd schema takes ParameterValues' content laxly: check each ParameterSet on its own
    ssv_schema = etree.XMLSchema(file=str(SCHEMA / "SystemStructureParameterValues.xsd"))
    sets = root.findall(".//ssv:ParameterSet", NS)
    assert len(sets) == 3   # imp, ttarc, plant
    for ps in sets:
        assert ssv_schema.validate(etree.fromstring(etree.tostring(ps))), ssv_schema.error_log
    with zipfile.ZipFile(paper_ssp) as zf:
        names = set(zf.namelist())
    assert {f"resources/{m}.fmu" for m in ("FlexibleLinkPlant", "ForceObserver", "Impedance", "TTARC",
                                           "Trajectory")} <= names
    comps = {c.get("name"): c for c in root.findall("ssd:System/ssd:Elements/ssd:Component", NS)}
    assert list(comps) == ["ttarc", "plant", "obs", "traj", "imp"]        # the Gauss-Seidel order

    def binding(comp, var):
        p = comps[comp].find(f".//ssv:Parameter[@name='{var}']", NS)
        return p[0].tag.split("}")[1], p[0].get("value")

    assert binding("imp", "K_d") == ("Real", "5.0")
    assert binding("imp", "M_d") == ("Real", "0.05")
    assert binding("plant", "n_modes") == ("Integer", "3")
    assert binding("plant", "seed") == ("Integer", "2024")                # experiment.seed, resolved
    conns = root.findall("ssd:System/ssd:Connections/ssd:Connection", NS)
    assert len(conns) == 17 + 2                                            # + the two env sources
    assert {(c.get("startElement"), c.get("startConnector"), c.get("endElement"), c.get("endConnector"))
            for c in conns} >= {("obs", "f_e_hat", "imp", "f_e"), ("obs", "f_e_hat", "ttarc", "f_e"),
                                (None, "plant_env_K_e", "plant", "env_K_e")}
    exp = root.find("ssd:DefaultExperiment", NS)
    assert (float(exp.get("startTime")), float(exp.get("stopTime"))) == (0.0, 14.0)
    ann = json.loads(root.find(f"ssd:Annotations/ssc:Annotation[@type='{ANNOTATION}']/slfm:Scenario", NS).text)
    assert ann["step"] == 0.001 and ann["ordering"] == "gauss-seidel"
    assert ann["sources"]["plant.env_K_e"]["times"] == [0.0, 5.5, 7.4, 9.415, 11.4]
    # fmpy reads it too
    from fmpy.ssp.ssd import read_ssd

    assert len(read_ssd(str(paper_ssp)).system.elements) == 5


def test_run_of_the_ssp_reproduces_the_scenario(paper_ssp):
    from native_support import run_set

    from orchestrator.api import check_scenario

    a = run_scenario(read_ssp(paper_ssp))
    b = run_set("paper_soft")   # the TOML's run, every input and output recorded, shared (session_cache.py)
    columns = ("time", *(f"{c}.{v.name}" for c, v in check_scenario(PAPER).record))
    assert a.status == b.status == "ok"
    assert a.data.dtype.names == columns   # the scenario's own record, in its order
    for n in columns:
        assert np.array_equal(a.data[n], b.data[n]), n


def _diffs(f, ours):
    n = min(len(f), len(ours) - 1)
    # fmpy's row i: values after its step i, labelled with the step's start time
    return {c: float(np.max(np.abs(f[c][:n] - ours[c][1:n + 1]))) for c in f.dtype.names[1:] if c in ours.dtype.names}


def test_fmpy_cross_check(paper_ssp):
    """fmpy.ssp's master on our export equals our Jacobi run bit for bit once
    its two own behaviours are replaced: connectors at 0.0 (no initial
    exchange) and time accumulated as t += h."""
    sc = read_ssp(paper_ssp)
    sc.experiment.ordering = "jacobi"
    ours = run_scenario(sc).data
    both, _ = fmpy_simulate(paper_ssp, our_initialisation=True, grid_time=True)
    d = _diffs(both, ours)
    assert len(d) >= 20 and max(d.values()) == 0.0, d
    # fmpy's own behaviours show within 2 s (past the trajectory's first transition at 1 s)
    plain, _ = fmpy_simulate(paper_ssp, stop=2.0)
    assert len(plain) == 2001             # one step past the stop time: 2000 additions of 0.001 < 2
    # the first step saw zeroed inputs (2.6e-4 V apart with the TTARC of issue 16; rounding would be ~1e-16)
    assert abs(plain["ttarc.u"][0] - ours["ttarc.u"][1]) > 1e-5
    d = _diffs(plain, ours)
    assert d["traj.y_d"] < 1e-10          # the trajectory alone only sees the accumulated time's rounding


def test_plant_pulse_through_the_cli(tmp_path):
    from orchestrator.cli import main

    ssp = tmp_path / "pulse.ssp"
    assert main(["export-ssp", str(ROOT / "scenarios/plant_pulse.toml"), str(ssp), "--quiet"]) == 0
    assert main(["run", str(ssp), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    assert (tmp_path / "out" / "pulse.csv").is_file()
    assert main(["check", str(ssp), "--quiet"]) == 0
    # constant sources became start values on the inputs
    root = _ssd(ssp)
    p = root.find(".//ssd:Component[@name='plant']//ssv:Parameter[@name='env_y_e']/ssv:Real", NS)
    assert float(p.get("value")) == pytest.approx(-25 * np.pi / 180, abs=0)
    ref = run_scenario(ROOT / "scenarios/plant_pulse.toml")
    got = run_scenario(read_ssp(ssp))
    for n in ref.data.dtype.names:
        assert np.array_equal(got.data[n], ref.data[n]), n


def test_mapped_vendor_block_round_trip(tmp_path):
    """A mapped block travels as the FMU's own names and units: bindings in
    FMU units, the conversions composed into a connection's LinearTransformation,
    and our annotation carries the map back."""
    from test_mapping import LINEAR, build_vendor_fmus

    fmus = build_vendor_fmus(tmp_path)
    toml = write_scenario(tmp_path, fmus, LINEAR)
    ssp = export_ssp(toml, tmp_path / "linear.ssp")
    root = _ssd(ssp)
    assert etree.XMLSchema(file=str(SCHEMA / "SystemStructureDescription.xsd")).validate(root)
    g = root.find(".//ssd:Component[@name='g']", NS)
    assert {c.get("name") for c in g.findall("ssd:Connectors/ssd:Connector", NS)} == {"u_deg", "y_deg", "n_steps"}
    assert float(g.find(".//ssv:Parameter[@name='bias_deg']/ssv:Real", NS).get("value")) == pytest.approx(2.0, abs=1e-14)
    lt = root.findall(".//ssd:Connection/ssc:LinearTransformation", NS)
    assert [(float(t.get("factor")), float(t.get("offset"))) for t in lt] == [(0.5, -0.25), (0.25, -1.0)]
    a, b = run_scenario(read_ssp(ssp)), run_scenario(toml)
    assert a.data.dtype.names == b.data.dtype.names
    for n in b.data.dtype.names:
        assert np.max(np.abs(a.data[n] - b.data[n])) < 1e-12, n


def test_bad_archives(tmp_path, paper_ssp):
    with pytest.raises(ScenarioError, match="must end in .ssp"):
        export_ssp(PAPER, tmp_path / "x.zip")
    with pytest.raises(ScenarioError, match="SSP file not found"):
        read_ssp(tmp_path / "none.ssp")
    bad = tmp_path / "bad.ssp"
    bad.write_text("not a zip")
    with pytest.raises(ScenarioError, match="not an SSP archive"):
        read_ssp(bad)
    # a foreign SSP without our annotation has no step size
    root = _ssd(paper_ssp)
    root.remove(root.find("ssd:Annotations", NS))
    foreign = tmp_path / "foreign.ssp"
    with zipfile.ZipFile(paper_ssp) as src, zipfile.ZipFile(foreign, "w") as dst:
        for n in src.namelist():
            dst.writestr(n, etree.tostring(root) if n == "SystemStructure.ssd" else src.read(n))
    with pytest.raises(ScenarioError) as ei:
        read_ssp(foreign)
    assert "no step size" in str(ei.value) and "\n" not in str(ei.value)


def test_study_subcommand_is_wired():
    from orchestrator.cli import build_parser

    args = build_parser().parse_args(["study", "--out", "/tmp/x", "--quiet"])
    assert args.func.__name__ == "_cmd_study" and args.out == "/tmp/x" and args.quiet
