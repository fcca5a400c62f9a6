"""The bad-input catalogue of the command line, scenario files and sweep designs
(docs/reliability.md lists each promise and the tests here that hold it).

Each case: the exit status the docs promise, one line naming the culprit, no
traceback, nothing written outside the output directory, results kept where
the docs say so.  In-process (``main([...])``) except where an exit code under
``ulimit -f`` or the fast exit needs a real process."""
from __future__ import annotations

import csv
import io
import json
import os
import resource
from pathlib import Path

import pytest
from catalogue_support import ROOT, check_refusal, refused, slfm
from orch_helpers import chain, write_scenario

pytest_plugins = ("orch_support",)  # the test_fmus fixture

PLANT_PULSE = ROOT / "scenarios" / "plant_pulse.toml"


@pytest.fixture
def work(tmp_path, monkeypatch):
    """A scratch directory as the working directory (default outputs land in it)."""
    monkeypatch.chdir(tmp_path)
    return tmp_path


@pytest.fixture
def good(work, test_fmus) -> Path:
    return write_scenario(work, test_fmus, chain())


@pytest.fixture(scope="module")
def plant(tmp_path_factory) -> Path:
    """plant_pulse with an absolute FMU path (a scenario to edit anywhere)."""
    from conftest import fmu_file

    fmu = fmu_file("FlexibleLinkPlant")
    p = tmp_path_factory.mktemp("plant") / "plant.toml"
    p.write_text(PLANT_PULSE.read_text().replace('"../fmus/FlexibleLinkPlant.fmu"', f'"{fmu}"'))
    return p


def edit(path: Path, old: str, new: str, name: str | None = None) -> Path:
    text = path.read_text()
    assert old in text, old
    out = path.with_name(name or f"edited_{path.name}")
    out.write_text(text.replace(old, new))
    return out


# -- files that cannot be read (root cause 2) ----------------------------------------

def test_scenario_not_utf8(work, good, capsys):
    bad = work / "latin1.toml"
    bad.write_bytes(good.read_bytes().replace(b"[experiment]", b"# caf\xe9\n[experiment]"))
    refused(capsys, work, "check", bad, names=[bad, "not UTF-8", "line 2"])


def test_scenario_is_a_directory(work, capsys):
    (work / "dir.toml").mkdir()
    refused(capsys, work, "run", work / "dir.toml", "--out", work / "o", names=["dir.toml", "is a directory"])


def test_scenario_missing(work, capsys):
    refused(capsys, work, "check", work / "none.toml", names=["none.toml", "not found"])


def test_scenario_unreadable(work, capsys):
    # /proc/self/mem opens but fails to read at offset 0 (EIO), also for root
    refused(capsys, work, "check", "/proc/self/mem", names=["/proc/self/mem", "cannot read"])


def test_scenario_too_big(work, good, capsys, monkeypatch):
    monkeypatch.setenv("SLFM_MAX_INPUT_MB", "1")
    big = work / "big.toml"
    big.write_text(good.read_text() + "#" * (2 * 2**20) + "\n")
    refused(capsys, work, "check", big, names=[big, "bytes", "1 MiB", "SLFM_MAX_INPUT_MB"])


def test_scenario_with_nul(work, good, capsys):
    bad = work / "nul.toml"
    bad.write_bytes(good.read_bytes() + b"\x00")
    refused(capsys, work, "check", bad, names=[bad, "NUL"])


def test_bad_bound_variable(work, good, capsys, monkeypatch):
    monkeypatch.setenv("SLFM_MAX_INPUT_MB", "lots")
    refused(capsys, work, "check", good, names=["SLFM_MAX_INPUT_MB", "'lots'", "whole number"])


def _csv_scenario(work, good, target: str) -> Path:
    return edit(good, '"integ.u" = 1.0', f'"integ.u" = {{ type = "csv", file = "{target}" }}', "csv.toml")


def test_csv_source_not_utf8(work, good, capsys):
    (work / "u.csv").write_bytes(b"time,value\n0.0,1.0\n0.005,\xff\n")
    sc = _csv_scenario(work, good, "u.csv")
    refused(capsys, work, "check", sc, names=[sc, 'sources."integ.u".file', "u.csv", "not UTF-8", "line 3"])


def test_csv_source_is_a_directory(work, good, capsys):
    (work / "d.csv").mkdir()
    sc = _csv_scenario(work, good, "d.csv")
    refused(capsys, work, "check", sc, names=[sc, 'sources."integ.u".file', "is a directory"])


def test_csv_source_missing(work, good, capsys):
    sc = _csv_scenario(work, good, "gone.csv")
    refused(capsys, work, "check", sc, names=[sc, 'sources."integ.u".file', "'gone.csv'", "not found"])


def test_csv_source_bad_header(work, good, capsys):
    (work / "h.csv").write_text("t,v\n0,1\n")
    sc = _csv_scenario(work, good, "h.csv")
    refused(capsys, work, "check", sc, names=["h.csv", "header", "time,value"])


def test_csv_source_bad_number(work, good, capsys):
    (work / "n.csv").write_text("time,value\n0,1\n0.005,one\n")
    sc = _csv_scenario(work, good, "n.csv")
    refused(capsys, work, "check", sc, names=["n.csv", "line 3", "two numbers"])


def test_csv_source_too_big(work, good, capsys, monkeypatch):
    monkeypatch.setenv("SLFM_MAX_INPUT_MB", "1")
    (work / "big.csv").write_text("time,value\n" + "0,1\n" * 300_000)
    sc = _csv_scenario(work, good, "big.csv")
    refused(capsys, work, "check", sc, names=[sc, 'sources."integ.u".file', "SLFM_MAX_INPUT_MB"])


@pytest.mark.parametrize("which", ["map", "sweep"])
@pytest.mark.parametrize("kind", ["not utf-8", "directory", "missing"])
def test_map_and_sweep_files_unreadable(work, good, capsys, which, kind):
    f = work / "m.toml"
    if kind == "not utf-8":
        f.write_bytes(b'[sweep]\n# \xc3\x28\n')
    elif kind == "directory":
        f.mkdir()
    want = {"not utf-8": "not UTF-8", "directory": "is a directory", "missing": "not found"}[kind]
    if which == "map":
        refused(capsys, work, "check", good, "--map", f"g1={f}", names=["--map", "g1", "m.toml", want])
    else:
        refused(capsys, work, "sweep", f, "--dry-run", names=["m.toml", want])


def test_sweep_scenario_is_a_directory(work, capsys):
    (work / "base").mkdir()
    f = work / "s.toml"
    f.write_text('[sweep]\nscenario = "base"\n[sweep.grid]\n"g1.k" = [1.0]\n')
    refused(capsys, work, "sweep", f, "--dry-run", names=["base", "is a directory"])


def test_ssp_path_is_a_directory(work, capsys):
    (work / "a.ssp").mkdir()
    refused(capsys, work, "check", work / "a.ssp", names=["a.ssp", "directory"])


def test_ssp_path_missing(work, capsys):
    refused(capsys, work, "run", work / "none.ssp", "--out", work / "o", names=["none.ssp", "not found"])


# -- output paths, checked before stepping (root cause 3) ----------------------------

def test_run_out_is_a_file(work, good, capsys):
    (work / "o").write_text("keep me")
    refused(capsys, work, "run", good, "--out", work / "o", names=["--out", "is a file"])
    assert (work / "o").read_text() == "keep me"


def test_run_out_parent_is_a_file(work, good, capsys):
    (work / "f").write_text("x")
    refused(capsys, work, "run", good, "--out", work / "f" / "sub", names=["--out", "parent", "is a file"])


def test_run_default_out_blocked(work, good, capsys):
    (work / "results").write_text("x")   # results/<stem>/ cannot be made
    refused(capsys, work, "run", good, names=["--out", "results", "is a file"])


def test_run_out_not_writable(work, good, capsys, monkeypatch):
    monkeypatch.setattr(os, "access", lambda p, mode: False)   # as for a read-only directory (root ignores modes)
    refused(capsys, work, "run", good, "--out", work / "o", names=["--out", "cannot write into"])


def test_run_result_file_is_a_directory(work, good, capsys):
    (work / "o" / "scenario.csv").mkdir(parents=True)
    refused(capsys, work, "run", good, "--out", work / "o", names=["out_dir", "scenario.csv", "is a directory"])


def test_export_out_is_a_directory(work, good, capsys):
    (work / "x.ssp").mkdir()
    refused(capsys, work, "export-ssp", good, work / "x.ssp", names=["x.ssp", "is a directory"])


def test_export_out_parent_is_a_file(work, good, capsys):
    (work / "f").write_text("x")
    refused(capsys, work, "export-ssp", good, work / "f" / "x.ssp", names=["x.ssp", "is a file"])


def test_export_out_not_ssp(work, good, capsys):
    refused(capsys, work, "export-ssp", good, work / "x.zip", names=["x.zip", "must end in .ssp"])


def test_sweep_out_is_a_file(work, good, capsys):
    (work / "o").write_text("x")
    refused(capsys, work, "sweep", good, "--grid", "g1.k=1,2", "--out", work / "o", names=["--out", "is a file"])


def test_run_that_cannot_write_keeps_whole_rows(work, good, capsys, monkeypatch):
    """A CSV write that fails half-way (as on a full disk): the rows written so far
    stay, cut at the last whole row, and the line says where."""
    from orchestrator import results

    real = results._csv_lines

    def fail_after(data):
        for i, line in enumerate(real(data)):
            if i == 4:
                raise OSError(28, "No space left on device")
            yield line

    monkeypatch.setattr(results, "_csv_lines", fail_after)
    out = work / "o"
    err = refused(capsys, work, "run", good, "--out", out, "--quiet", code=1, allowed=out,
                  names=["scenario.csv", "No space left", "kept the first", "scenario.partial.csv", "scenario.json"])
    assert "first 3 of 11 rows" in err
    rows = list(csv.reader(io.StringIO((out / "scenario.partial.csv").read_text())))
    assert rows[0] == ["time", "integ.y", "g1.y", "g2.y"] and len(rows) == 4
    meta = json.loads((out / "scenario.json").read_text())
    assert meta["rows_written"] == 3 and "No space left" in meta["write_error"]
    assert not (out / "scenario.csv").exists() and not list(out.glob("*.part"))


def _fsize(limit_bytes):
    def set_limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))
    return set_limit


def test_run_under_ulimit_f(tmp_path, test_fmus):
    """`ulimit -f`: exit 1, one line, the whole rows that fit kept, the JSON written."""
    sc = write_scenario(tmp_path, test_fmus, chain(stop=20.0))     # a CSV of about 1.2 MB
    out = tmp_path / "o"
    p = slfm("run", sc, "--out", out, "--quiet", preexec_fn=_fsize(600_000))
    check_refusal(p.returncode, p.stderr, 1, names=["scenario.csv", "File too large", "scenario.partial.csv"])
    kept = (out / "scenario.partial.csv").read_text()
    assert kept.endswith("\n") and 0 < len(kept) <= 600_000
    rows = list(csv.reader(io.StringIO(kept)))
    assert all(len(r) == 4 for r in rows) and rows[1][0] == "0.0"
    assert json.loads((out / "scenario.json").read_text())["rows_written"] == len(rows) - 1
    assert not (out / "scenario.csv").exists() and not list(out.glob("*.part"))


def test_export_under_ulimit_f(tmp_path, test_fmus):
    sc = write_scenario(tmp_path, test_fmus, chain())
    p = slfm("export-ssp", sc, tmp_path / "x.ssp", preexec_fn=_fsize(20_000))
    check_refusal(p.returncode, p.stderr, 1, names=["x.ssp", "File too large", "nothing was written"])
    assert not (tmp_path / "x.ssp").exists() and not list(tmp_path.glob("*.part"))


# -- bounds on sizes (root cause 4) ---------------------------------------------------

@pytest.mark.parametrize("exp, names", [
    ("start = -1e308\nstop = 1e308\nstep = 1.0", ["experiment.step", "time resolution"]),    # span overflows
    ("start = -1e308\nstop = 1e308\nstep = 1e300", ["experiment.stop", "inf steps", "SLFM_MAX_STEPS"]),
    ("stop = 1.0\nstep = 5e-324", ["experiment.step", "time resolution"]),
    ("stop = 1.0\nstep = 1e-300", ["experiment.step", "time resolution"]),
    ("start = 1e9\nstop = 1000000001.0\nstep = 1e-9", ["experiment.step", "time resolution"]),
    ("stop = 1e6\nstep = 1e-6", ["experiment.stop", "1000000000000.0 steps", "the bound is 1000000000"]),
    ("stop = 1e4\nstep = 1e-6", ["experiment.stop", "10000000000.0 steps", "SLFM_MAX_STEPS"]),
    ("stop = 1.7976931348623157e308\nstep = 1e299", ["experiment.stop", "SLFM_MAX_STEPS"]),
])
def test_extreme_time_grids(work, good, capsys, exp, names):
    sc = edit(good, 'stop = 0.01\nstep = 0.001', exp)
    refused(capsys, work, "check", sc, names=[sc, *names])


def test_memory_bound_in_check(work, good, capsys, monkeypatch):
    sc = edit(good, "stop = 0.01", "stop = 100.0")   # 1e5 steps x 3 columns: about 3 MiB
    monkeypatch.setenv("SLFM_MAX_MEMORY_MB", "1")
    refused(capsys, work, "check", sc, names=[sc, "record", "100000 steps x 3 recorded", "SLFM_MAX_MEMORY_MB",
                                              "record.decimation"])


def test_memory_bound_by_default(work, good, capsys):
    sc = edit(good, "stop = 0.01\nstep = 0.001", "stop = 1000.0\nstep = 1e-6")   # 1e9 steps: about 30 GiB
    refused(capsys, work, "run", sc, "--out", work / "o", names=[sc, "MiB", "the bound is 4096"])
    assert not (work / "o").exists()


def test_tiny_max_substep(work, plant, capsys):
    refused(capsys, work, "check", plant, "--param", "plant.max_substep=1e-300",
            names=["--param plant.max_substep", "substeps per step", "SLFM_MAX_SUBSTEPS"])


def test_tiny_max_substep_in_the_file(work, plant, capsys):
    sc = edit(plant, "n_modes = 3", "n_modes = 3\nmax_substep = 1e-9")
    refused(capsys, work, "run", sc, "--out", work / "o", names=[sc, "parameters.max_substep", "1e+06 substeps"])


@pytest.mark.parametrize("args, names", [
    (["--grid", "g1.k=linspace:0,1,1000000000000"], ["--grid", "linspace", "SLFM_MAX_RUNS"]),
    (["--grid", "g1.k=linspace:0,1,1000", "--grid", "g2.k=linspace:0,1,1000", "--grid", "integ.y0=linspace:0,1,1000"],
     ["1000 x 1000 x 1000 grid points", "1000000000 runs", "SLFM_MAX_RUNS"]),
    (["--grid", "g1.k=1,2", "--vary", "g2.k=uniform:1,2", "--samples", "1000000000000"],
     ["2000000000000 runs", "SLFM_MAX_RUNS"]),
    (["--grid", "g1.k=1,2", "--workers", "100000"], ["--workers 100000", "SLFM_MAX_WORKERS"]),
    (["--grid", "g1.k=1,2", "--dry-run", "-1"], ["--dry-run -1"]),
    (["--grid", "g1.k=1,2", "--reproduce", "1000000000000000"], ["--reproduce", "runs 0 .. 1"]),
    (["--grid", "g1.k=linspace:0,1,1.5"], ["--grid", "whole number"]),
    (["--grid", "g1.k=1,nan"], ["--grid", "finite"]),
    (["--vary", "g1.k=uniform:2,1", "--samples", "2"], ["--vary", "low < high"]),
    (["--vary", "g1.k=normal:0", "--samples", "2"], ["--vary", "two values"]),
    (["--grid", "g1=1,2"], ["--grid", "component.variable"]),
    (["--grid", "g1.k"], ["--grid", "component.variable=SPEC"]),
])
def test_sweep_sizes_and_grammar(work, good, capsys, args, names):
    refused(capsys, work, "sweep", good, "--dry-run", "3", *args, names=names)


def test_dry_run_without_a_number_lists_all_and_runs_nothing(work, good, capsys):
    from orchestrator.cli import main

    rc = main(["sweep", str(good), "--grid", "g1.k=1,2,3", "--vary", "g2.k=uniform:1,2", "--samples", "2", "--dry-run"])
    out, err = capsys.readouterr()
    assert rc == 0 and not err
    assert out.count("  run ") == 6 and "run 5:" in out
    assert not (work / "results").exists()


def test_dry_run_of_a_huge_grid_lists_the_first(work, good, capsys, monkeypatch):
    from orchestrator.cli import main

    monkeypatch.setenv("SLFM_MAX_RUNS", str(10**12))
    grid = ["--grid", "g1.k=linspace:0,1,1000000", "--grid", "g2.k=linspace:0,1,1000000"]
    rc = main(["sweep", str(good), *grid, "--reproduce", "999999999999"])
    out, _ = capsys.readouterr()
    assert rc == 0 and "--param g1.k=1.0 --param g2.k=1.0" in out
    rc = main(["sweep", str(good), *grid, "--dry-run", "2"])
    out, _ = capsys.readouterr()
    assert rc == 0 and out.count("  run ") == 2 and "run 1: " in out
    assert "(1000000 values)" in out and len(out) < 2000     # the description does not list a million values


# -- values and names (root cause 7) --------------------------------------------------

@pytest.mark.parametrize("value", ["4294967299", "2147483648", "-2147483649"])
def test_integer_beyond_32_bits(work, plant, capsys, value):
    refused(capsys, work, "check", plant, "--param", f"plant.n_modes={value}",
            names=["--param plant.n_modes", value, "FMI Integer", "-2147483648 .. 2147483647"])


def test_integer_beyond_32_bits_in_the_file(work, plant, capsys):
    sc = edit(plant, "n_modes = 3", "env_dir = 9999999999")
    refused(capsys, work, "check", sc, names=[sc, "parameters.env_dir", "9999999999", "FMI Integer"])


def test_seed_beyond_32_bits(work, good, capsys):
    sc = edit(good, 'ordering = "gauss-seidel"', 'ordering = "gauss-seidel"\nseed = 4294967296')
    refused(capsys, work, "check", sc, names=[sc, "experiment.seed", "4294967296", "0 .. 2**31-1"])


@pytest.mark.parametrize("source, names", [
    ('{ type = "step", time = "5 deg", after = 1.0 }', ['sources."integ.u".time', "must be a time"]),
    ('{ type = "table", times = [0.0, "2 m"], values = [0.0, 1.0] }', ['sources."integ.u".times[1]', "must be a time"]),
    ('{ type = "table", times = [0.0, 0.005], values = ["1 deg", "2 deg"], unit = "V" }',
     ['sources."integ.u".values[0]', "'rad'", "'V'"]),
    ('{ type = "constant", value = "1 N", unit = "mm" }', ['sources."integ.u".value', "'N'", "'m'"]),
    ('{ type = "step", time = 0.005, before = "1 mV", after = "1 deg" }', ['sources."integ.u"', "mixes units"]),
    ('{ type = "table", times = [0.0, 0.005], values = [1.0, 2.0], unit = "furlong" }', ["unknown unit 'furlong'"]),
])
def test_units_on_every_quantity(work, good, capsys, source, names):
    sc = edit(good, '"integ.u" = 1.0', f'"integ.u" = {source}')
    refused(capsys, work, "check", sc, names=[sc, *names])


@pytest.mark.parametrize("name", ["'a,b'", "'a\"b'", "'a b'", "'é'", "'1st'", "''"])
def test_component_names_that_would_break_the_header(work, good, capsys, name):
    sc = edit(good, "[components.g2]", f"[components.{name}]")
    refused(capsys, work, "check", sc, names=[sc, "components.", "component name", "letters, digits"])


@pytest.mark.parametrize("contract", ['"y,z"', '"y\\nz"', '" y"'])
def test_map_names_that_would_break_the_header(work, good, capsys, contract):
    sc = edit(good, "[components.g2]", f"[components.g1.map]\n{contract} = \"y\"\n\n[components.g2]")
    refused(capsys, work, "check", sc, names=[sc, "components.g1.map", "variable name"])


def test_recorded_fmu_name_that_would_break_the_header(work, good, capsys, monkeypatch):
    """An FMU whose variable name holds a comma: refused where it would be recorded."""
    from orchestrator import interface

    real = interface.read_fmu

    def with_comma(path, *a, **k):
        info = real(path, *a, **k)
        if "Gain" not in Path(path).name:
            return info
        vars_ = {("y,1" if n == "y" else n): (v if n != "y" else interface.VarInfo(
            "y,1", v.vr, v.type, v.causality, v.variability, v.unit, v.start, v.description))
            for n, v in info.vars.items()}
        return interface.FmuInfo(info.path, info.guid, info.model_name, info.model_identifier,
                                 info.description, vars_, info.md)

    monkeypatch.setattr(interface, "read_fmu", with_comma)
    sc = edit(good, 'variables = ["integ.y", "g1.y", "g2.y"]', 'variables = ["integ.y", "g1.*"]')
    sc = edit(sc, 'from = "g1.y"', 'from = "g1.y,1"')
    refused(capsys, work, "check", sc, names=[sc, "record.variables[1]", "g1.y,1", "','", "CSV header", "map"])


@pytest.mark.parametrize("argv, names", [
    (["--param", "g1.k"], ["--param", "component.variable=value"]),
    (["--param", "g9.k=1"], ["--param", "g9.k", "unknown component"]),
    (["--seed", "-1"], ["--seed", "2**31-1"]),
    (["--scale", "integ.u=nan"], ["--scale integ.u", "finite"]),
    (["--scale", "g1.u=2"], ["--scale g1.u", "no source drives"]),
    (["--fmu", "g1=/nonexistent.fmu"], ["--fmu", "/nonexistent.fmu", "not found"]),
    (["--fmu", "g1=/proc/self/mem"], ["--fmu", "not a readable FMU"]),
    (["--param", "g1.k=inf"], ["--param g1", "must be finite"]),
    (["--param", "g1.k=5 deg"], ["--param g1.k", "unit mismatch"]),
])
def test_bad_overrides(work, good, capsys, argv, names):
    refused(capsys, work, "run", good, "--out", work / "o", *argv, names=names)
    assert not (work / "o").exists()


def test_run_refused_keeps_an_existing_result(work, good, capsys):
    """A refused run never touches the results of the last good one."""
    from orchestrator.cli import main

    out = work / "o"
    assert main(["run", str(good), "--out", str(out), "--quiet"]) == 0
    capsys.readouterr()
    before = (out / "scenario.csv").read_bytes()
    refused(capsys, work, "run", good, "--out", out, "--param", "g1.k=oops", names=["--param g1.k"])
    assert (out / "scenario.csv").read_bytes() == before


def test_sweep_table_that_cannot_be_written(work, good, capsys, monkeypatch):
    """A disk that fills up during a sweep: exit 1, one line, the rows written before kept."""
    from orchestrator.sweep.table import Table

    real, calls = Table._flush, []

    def flush(self):
        calls.append(1)
        if len(calls) == 3:             # the header, run 0, then run 1 fails
            raise OSError(28, "No space left on device")
        real(self)

    monkeypatch.setattr(Table, "_flush", flush)
    out = work / "sw"
    refused(capsys, work, "sweep", good, "--grid", "g1.k=1,2,3", "--workers", "1", "--out", out, "--quiet",
            code=1, allowed=out, names=["table.csv", "No space left", "keeps every run written before"])
    rows = list(csv.reader(io.StringIO((out / "table.csv").read_text())))
    assert rows[0][:2] == ["run", "seed"] and [r[0] for r in rows[1:]][:1] == ["0"]
    assert json.loads((out / "sweep.json").read_text())["n_runs"] == 3


@pytest.mark.parametrize("which", ["scenario", "map", "sweep", "param"])
def test_deeply_nested_toml(work, good, capsys, which):
    deep = "x = " + "[" * 50_000 + "]" * 50_000 + "\n"
    f = work / "deep.toml"
    f.write_text(deep)
    if which == "scenario":
        refused(capsys, work, "check", f, names=["deep.toml", "nested too deeply"])
    elif which == "map":
        refused(capsys, work, "check", good, "--map", f"g1={f}", names=["deep.toml", "nested too deeply"])
    elif which == "sweep":
        refused(capsys, work, "sweep", f, "--dry-run", names=["deep.toml", "nested too deeply"])
    else:
        line = refused(capsys, work, "check", good, "--param", "g1.k=" + "[" * 50_000, names=["--param g1.k", "is Real"])
        assert len(line) < 400   # the value is clipped


@pytest.mark.parametrize("kind, names", [("missing", ["FMU file not found"]), ("directory", ["is a directory"]),
                                         ("not a zip", ["not a readable FMU"]), ("io error", ["not a readable FMU"])])
def test_info_of_a_bad_fmu(work, capsys, kind, names):
    f = work / "x.fmu"
    if kind == "directory":
        f.mkdir()
    elif kind == "not a zip":
        f.write_bytes(b"PK\x03\x04 not really")
    elif kind == "io error":
        f = Path("/proc/self/mem")
    refused(capsys, work, "info", f, names=[f, *names])
