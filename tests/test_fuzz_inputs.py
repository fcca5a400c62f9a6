"""Property-based fuzzing of what users and archives hand the master: the
scenario parser, the sweep grammar and the SSP reader.  Random and mutated
inputs end in a valid result or a ScenarioError (one line), never in any
other exception (docs/reliability.md).  Derandomised, so CI sees the same
examples every time."""
from __future__ import annotations

import itertools
import json
import zipfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from orch_helpers import chain, write_scenario

from orchestrator.interface import wire
from orchestrator.scenario import ScenarioError
from orchestrator.scenario_file import parse_scenario
from orchestrator.sweep.design import parse_grid, parse_vary

pytest_plugins = ("orch_support",)  # the test_fmus fixture

FUZZ = settings(max_examples=80, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])


def clean(fn, *args, **kwargs):
    """``fn``'s result, or None for a ScenarioError of one line; anything else fails the test."""
    try:
        return fn(*args, **kwargs)
    except ScenarioError as exc:
        assert "\n" not in str(exc), str(exc)
        return None


@pytest.fixture(scope="module")
def base(tmp_path_factory, test_fmus):
    d = tmp_path_factory.mktemp("fuzz")
    text = chain().replace('"integ.u" = 1.0',
                           '"integ.u" = { type = "table", times = [0.0, "5 ms"], values = [1.0, 2.0] }')
    return write_scenario(d, test_fmus, text)


# -- the scenario parser ----------------------------------------------------------------

ODD = ["nan", "inf", "-inf", "1e308", "-1e308", "5e-324", "0", "-0.0", "4294967296", "-9223372036854775808",
       '"1 deg"', '"5 furlong"', '"-"', "true", "[]", "{}", '"*.*"', '"a.b"', '"../x"', '"\\u0000"', '""',
       '"g1.y,1"', "[1, [2]]", "{ type = \"csv\", file = \"/etc/passwd\" }"]


@st.composite
def mutated(draw, text: str) -> str:
    lines = text.splitlines()
    for _ in range(draw(st.integers(1, 4))):
        i = draw(st.integers(0, len(lines) - 1))
        op = draw(st.sampled_from(["value", "delete", "duplicate", "chars", "key"]))
        line = lines[i]
        if op == "value" and "=" in line:
            lines[i] = line.split("=", 1)[0] + "= " + draw(st.sampled_from(ODD))
        elif op == "delete":
            del lines[i]
            lines = lines or [""]
        elif op == "duplicate":
            lines.insert(i, line)
        elif op == "key" and "=" in line:
            lines[i] = draw(st.sampled_from(["step", "stop", "fmu", "from", "to", "type", "times", "unit",
                                             "decimation", "variables", "seed", "order", "\"x.y\"", "map"])) \
                + " =" + line.split("=", 1)[1]
        else:
            j = draw(st.integers(0, len(line)))
            lines[i] = line[:j] + draw(st.text(alphabet="[]{}=\".,*-_ 0123456789eE\\'\n#", max_size=6)) + line[j:]
    return "\n".join(lines) + "\n"


@FUZZ
@given(data=st.data())
def test_mutated_scenarios_are_refused_cleanly_or_valid(base, data):
    text = data.draw(mutated(base.read_text()))
    sc = clean(parse_scenario, text, base)
    if sc is not None:
        clean(wire, sc)


toml_scalars = st.one_of(st.integers(-2**63, 2**63 - 1), st.floats(allow_nan=True), st.booleans(),
                         st.text(max_size=12), st.sampled_from(["1 ms", "-25 deg", "0.5 N/m", "g1.y", "*.*"]))
toml_values = st.recursive(toml_scalars, lambda inner: st.lists(inner, max_size=4)
                           | st.dictionaries(st.sampled_from(["type", "value", "times", "values", "file", "unit",
                                                              "name", "factor", "from", "to", "fmu"]), inner,
                                             max_size=4), max_leaves=12)


@FUZZ
@given(doc=st.dictionaries(st.sampled_from(["experiment", "components", "connections", "sources", "record",
                                            "sweep", "other"]),
                           st.dictionaries(st.sampled_from(["start", "stop", "step", "ordering", "order", "seed",
                                                            "g1", "integ", "variables", "decimation", "integ.u"]),
                                           toml_values, max_size=5),
                           max_size=6))
def test_random_documents_are_refused_cleanly_or_valid(base, doc):
    sc = clean(parse_scenario, _toml_doc(doc), base)
    if sc is not None:
        clean(wire, sc)


def _toml_doc(doc: dict) -> str:
    from orchestrator.toml_text import toml_value as _toml

    out = []
    for table, body in doc.items():
        out.append(f"[{table}]")
        out += [f"{json.dumps(k)} = {_toml(v)}" for k, v in body.items()]
    return "\n".join(out) + "\n"


# -- the sweep grammar ------------------------------------------------------------------

specs = st.text(alphabet="0123456789.,:-+eE *linspacuformgrl naifdN/", max_size=30) | st.builds(
    lambda d, a, b, n: f"{d}:{a},{b}" + (f",{n}" if n else ""),
    st.sampled_from(["linspace", "uniform", "loguniform", "normal", "beta", ""]),
    st.sampled_from(["0", "-1", "1e308", "nan", "1 deg", "", "0.5"]),
    st.sampled_from(["1", "0", "-inf", "2", "1e-320", "x"]),
    st.sampled_from(["", "3", "0", "1e15", "2.5", "-1"]))
names = st.sampled_from(["g1.k", "g1.k*", "g1", ".k", "g1.", "g1.k**", " g1.k ", "a.b.c", "*"])


@FUZZ
@given(name=names, spec=specs)
def test_grid_and_vary_specs_are_refused_cleanly_or_parsed(name, spec):
    for parse in (parse_grid, parse_vary):
        f = clean(parse, name, spec, "--fuzz", name)
        if f is not None and f.values:
            assert len(f.values) <= 10**6


@FUZZ
@given(grid=st.lists(st.builds(lambda n, s: f"{n}={s}", names, specs), max_size=3),
       vary=st.lists(st.builds(lambda n, s: f"{n}={s}", names, specs), max_size=2),
       samples=st.sampled_from([None, 0, 1, 3, 10**13]))
def test_sweep_designs_are_refused_cleanly_or_bounded(base, grid, vary, samples):
    from orchestrator.limits import limit
    from orchestrator.sweep.design import load_design

    got = clean(load_design, base, grid=grid, vary=vary, samples=samples)
    if got is not None:
        design = got[0]
        assert design.n_runs <= limit("runs")
        first = list(itertools.islice(design.iter_runs(), 3))
        assert [r.index for r in first] == list(range(len(first)))
        assert design.run(len(first) - 1) == first[-1]


# -- the SSP reader ---------------------------------------------------------------------

@pytest.fixture(scope="module")
def good_ssp(tmp_path_factory, base):
    from orchestrator.ssp import export_ssp

    return export_ssp(base, tmp_path_factory.mktemp("fuzz_ssp") / "chain.ssp")


_count = itertools.count()


def _read(tmp: Path, files: dict[str, bytes]):
    path = tmp / f"f{next(_count)}.ssp"
    with zipfile.ZipFile(path, "w") as zf:
        for n, b in files.items():
            zf.writestr(n, b)
    _read_archive(path)


def _read_archive(path: Path):
    """Read (and check) the archive at ``path``, then remove it and what it unpacked."""
    from orchestrator import ssp

    try:
        sc = clean(ssp.read_ssp, path)
        if sc is not None:
            clean(wire, sc)
    finally:
        ssp.remove_unpacked()
        path.unlink()


def _members(ssp: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(ssp) as zf:
        return {n: zf.read(n) for n in zf.namelist()}


@FUZZ
@given(data=st.data())
def test_mutated_ssd_xml_is_refused_cleanly_or_valid(good_ssp, tmp_path_factory, data):
    files = _members(good_ssp)
    xml = bytearray(files["SystemStructure.ssd"])
    for _ in range(data.draw(st.integers(1, 6))):
        i = data.draw(st.integers(0, len(xml) - 1))
        op = data.draw(st.sampled_from(["flip", "delete", "insert"]))
        if op == "flip":
            xml[i] = data.draw(st.sampled_from(list(b"<>\"'=&;/ 0a-.\x00\xff")))
        elif op == "delete":
            del xml[i:i + data.draw(st.integers(1, 40))]
        else:
            xml[i:i] = data.draw(st.sampled_from([b"<x/>", b"&amp;", b"&lol;", b"]]>", b'="0"', b"nan", b"..",
                                                  b"<!--", b"\xc3"]))
    files["SystemStructure.ssd"] = bytes(xml)
    _read(tmp_path_factory.getbasetemp(), files)


json_values = st.recursive(st.none() | st.booleans() | st.integers(-2**70, 2**70) | st.floats()
                           | st.text(max_size=8), lambda inner: st.lists(inner, max_size=3)
                           | st.dictionaries(st.text(max_size=6), inner, max_size=3), max_leaves=8)


@FUZZ
@given(data=st.data())
def test_mutated_annotations_are_refused_cleanly_or_valid(good_ssp, tmp_path_factory, data):
    from lxml import etree

    from orchestrator.ssp import ANNOTATION, NS

    files = _members(good_ssp)
    root = etree.fromstring(files["SystemStructure.ssd"])
    el = root.find(f"ssd:Annotations/ssc:Annotation[@type='{ANNOTATION}']/slfm:Scenario", NS)
    doc = json.loads(el.text)
    for _ in range(data.draw(st.integers(1, 3))):
        key = data.draw(st.sampled_from(sorted(doc) + ["extra"]))
        path = [key]
        target = doc
        while isinstance(target.get(path[-1]), dict) and target[path[-1]] and data.draw(st.booleans()):
            target = target[path[-1]]
            path.append(data.draw(st.sampled_from(sorted(target))))
        target[path[-1]] = data.draw(json_values)
    el.text = json.dumps(doc)
    files["SystemStructure.ssd"] = etree.tostring(root)
    _read(tmp_path_factory.getbasetemp(), files)


@FUZZ
@given(data=st.data())
def test_mutated_archive_bytes_are_refused_cleanly(good_ssp, tmp_path_factory, data):
    blob = bytearray(good_ssp.read_bytes())
    for _ in range(data.draw(st.integers(1, 8))):
        # mostly in the central directory and the .ssd (the end), where a flip changes the structure
        i = len(blob) - 1 - data.draw(st.integers(0, min(len(blob) - 1, 4096)))
        blob[i] = data.draw(st.integers(0, 255))
    path = tmp_path_factory.getbasetemp() / f"b{next(_count)}.ssp"
    path.write_bytes(bytes(blob))
    _read_archive(path)


# -- command-line overrides ---------------------------------------------------------------

cli_text = st.one_of(st.sampled_from(ODD), st.text(max_size=10),
                     st.builds(lambda n, u: f"{n} {u}", st.sampled_from(["1", "-2.5", "1e400", "nan"]),
                               st.sampled_from(["deg", "ms", "N", "x", ""])))
refs = st.sampled_from(["g1.k", "g2.k", "integ.y0", "integ.u", "g1.u", "g9.k", "g1", ".", "g1.y", "integ.seed"])


@FUZZ
@given(param=st.dictionaries(refs, cli_text, max_size=3), start=st.dictionaries(refs, cli_text, max_size=2),
       scale=st.dictionaries(refs, cli_text, max_size=2), seed=st.none() | cli_text | st.integers(-2**40, 2**40))
def test_overrides_are_refused_cleanly_or_valid(base, param, start, scale, seed):
    from orchestrator.api import check_scenario

    clean(check_scenario, base, {"param": param, "start": start, "scale": scale, "seed": seed})
