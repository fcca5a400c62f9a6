"""The bad-input catalogue of SSP archives (docs/reliability.md, "SSP"): an
archive is untrusted input, confined to itself and its temporary directory.

Each case mutates one valid export of a small scenario and checks the
refusal: exit 2, one line naming the archive and the part of it, no
traceback, nothing written outside, nothing from outside read or shown, no
unpacked directory left behind."""
from __future__ import annotations

import json
import stat
import zipfile
from pathlib import Path

import pytest
from catalogue_support import check_refusal, refused, slfm
from lxml import etree
from orch_helpers import chain, write_scenario

from orchestrator.ssp import ANNOTATION, NS

pytest_plugins = ("orch_support",)  # the test_fmus fixture

SECRET = "slfm-secret-7f3a"


@pytest.fixture(scope="module")
def good_ssp(tmp_path_factory, test_fmus) -> Path:
    """An export of the chain with a time-varying source (so the annotation has one)."""
    from orchestrator.ssp import export_ssp

    d = tmp_path_factory.mktemp("good_ssp")
    sc = write_scenario(d, test_fmus, chain().replace(
        '"integ.u" = 1.0', '"integ.u" = { type = "table", times = [0.0, 0.005], values = [1.0, 2.0] }'))
    return export_ssp(sc, d / "chain.ssp")


@pytest.fixture
def work(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "secret.csv").write_text(f"time,value\n0,1\n{SECRET},2\n")
    return tmp_path


def members(ssp: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(ssp) as zf:
        return {n: zf.read(n) for n in zf.namelist()}


def pack(path: Path, files: dict[str, bytes], raw: list[tuple[zipfile.ZipInfo, bytes]] = ()) -> Path:
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for n, b in files.items():
            zf.writestr(n, b)
        for info, b in raw:
            zf.writestr(info, b)
    return path


def ssd_of(ssp: Path) -> etree._Element:
    return etree.fromstring(members(ssp)["SystemStructure.ssd"])


def with_ssd(good: Path, out: Path, root_or_bytes) -> Path:
    files = members(good)
    files["SystemStructure.ssd"] = (root_or_bytes if isinstance(root_or_bytes, bytes)
                                    else etree.tostring(root_or_bytes, xml_declaration=True, encoding="UTF-8"))
    return pack(out, files)


def with_annotation(good: Path, out: Path, edit) -> Path:
    """The archive with its annotation JSON replaced by ``edit(doc)`` (a dict, or text)."""
    root = ssd_of(good)
    el = root.find(f"ssd:Annotations/ssc:Annotation[@type='{ANNOTATION}']/slfm:Scenario", NS)
    got = edit(json.loads(el.text))
    el.text = got if isinstance(got, str) else json.dumps(got)
    return with_ssd(good, out, root)


def check(capsys, work, ssp, *names, absent=(SECRET, "root:")):
    return refused(capsys, work, "check", ssp, names=[ssp.name, *names], absent=absent)


# -- the archive itself: entries confined to it ---------------------------------------

@pytest.mark.parametrize("entry, why", [
    ("../evil.txt", "'..'"),
    ("resources/../../evil.txt", "'..'"),
    ("/tmp/slfm_evil_abs.txt", "absolute"),
    ("C:/evil.txt", "absolute"),
    ("..\\evil.txt", "backslash"),
])
def test_entries_outside_the_archive(work, good_ssp, capsys, entry, why):
    bad = pack(work / "slip.ssp", {**members(good_ssp), entry: b"evil"})
    check(capsys, work, bad, "zip entry", "refused", why, absent=(entry,))
    assert not (work.parent / "evil.txt").exists() and not Path("/tmp/slfm_evil_abs.txt").exists()


def test_symlink_entry(work, good_ssp, capsys):
    info = zipfile.ZipInfo("resources/link")
    info.external_attr = (stat.S_IFLNK | 0o777) << 16
    bad = pack(work / "link.ssp", members(good_ssp), raw=[(info, b"/etc/passwd")])
    check(capsys, work, bad, "zip entry", "symbolic link")


def test_not_a_zip(work, capsys):
    bad = work / "junk.ssp"
    bad.write_bytes(b"PK\x03\x04" + b"\x00" * 100)
    check(capsys, work, bad, "not an SSP archive")


def test_truncated_zip(work, good_ssp, capsys):
    data = good_ssp.read_bytes()
    bad = work / "cut.ssp"
    bad.write_bytes(data[: len(data) // 2])
    check(capsys, work, bad, "not an SSP archive")


def test_no_ssd(work, good_ssp, capsys):
    files = members(good_ssp)
    del files["SystemStructure.ssd"]
    check(capsys, work, pack(work / "nossd.ssp", files), "no SystemStructure.ssd")


def test_too_many_entries(work, good_ssp, capsys, monkeypatch):
    monkeypatch.setenv("SLFM_MAX_SSP_ENTRIES", "2")
    bad = pack(work / "many.ssp", members(good_ssp))
    check(capsys, work, bad, "zip entries", "too many", "SLFM_MAX_SSP_ENTRIES")


def test_unpacks_too_large(work, good_ssp, capsys, monkeypatch):
    monkeypatch.setenv("SLFM_MAX_SSP_MB", "1")
    bad = pack(work / "bomb.ssp", {**members(good_ssp), "resources/zeros.bin": b"\x00" * (3 * 2**20)})
    check(capsys, work, bad, "bytes unpacked", "too large", "SLFM_MAX_SSP_MB")


# -- the XML ---------------------------------------------------------------------------

def test_malformed_xml(work, good_ssp, capsys):
    xml = members(good_ssp)["SystemStructure.ssd"]
    check(capsys, work, with_ssd(good_ssp, work / "cut.ssp", xml[: len(xml) // 2]), "SystemStructure.ssd",
          "malformed XML")


def test_xml_external_entity_is_not_read(work, good_ssp, capsys):
    xml = members(good_ssp)["SystemStructure.ssd"].decode()
    secret = work / "secret.csv"
    xml = xml.replace("<?xml version='1.0' encoding='UTF-8'?>",
                      f"<?xml version='1.0' encoding='UTF-8'?>\n<!DOCTYPE x [<!ENTITY xxe SYSTEM \"file://{secret}\">]>")
    xml = xml.replace('name="scenario"', 'name="&xxe;"', 1)
    check(capsys, work, with_ssd(good_ssp, work / "xxe.ssp", xml.encode()), "SystemStructure.ssd",
          "external entity")


def test_entity_expansion_bomb(work, good_ssp, capsys):
    xml = members(good_ssp)["SystemStructure.ssd"].decode()
    ents = '<!ENTITY a0 "lol">' + "".join(f'<!ENTITY a{i} "{("&a%d;" % (i - 1)) * 10}">' for i in range(1, 12))
    xml = xml.replace("<?xml version='1.0' encoding='UTF-8'?>",
                      f"<?xml version='1.0' encoding='UTF-8'?>\n<!DOCTYPE x [{ents}]>")
    xml = xml.replace('name="scenario"', 'name="&a11;"', 1)
    check(capsys, work, with_ssd(good_ssp, work / "lol.ssp", xml.encode()), "SystemStructure.ssd",
          "amplification")


def _component(root, name):
    return root.find(f"ssd:System/ssd:Elements/ssd:Component[@name='{name}']", NS)


@pytest.mark.parametrize("source, shown", [("../outside.fmu", "../outside.fmu"), ("/etc/passwd", "/etc/passwd"),
                                           ("", None)])
def test_component_source_outside_the_archive(work, good_ssp, capsys, source, shown):
    root = ssd_of(good_ssp)
    _component(root, "g1").set("source", source)
    (work / "outside.fmu").write_bytes(b"x")
    bad = with_ssd(good_ssp, work / "src.ssp", root)
    check(capsys, work, bad, "ssd:Component g1.source", "inside the archive", absent=(SECRET, shown or "\x00"))


def test_component_name_that_breaks_the_header(work, good_ssp, capsys):
    root = ssd_of(good_ssp)
    _component(root, "g2").set("name", "g,2")
    check(capsys, work, with_ssd(good_ssp, work / "name.ssp", root), "ssd:Component", "'g,2'", "component name")


def _parameter(root, comp, name):
    return _component(root, comp).find(f".//ssv:Parameter[@name='{name}']", NS)


@pytest.mark.parametrize("typ, value, names", [
    ("Real", "abc", ["ssv:Parameter k", "must be a number"]),
    ("Real", "inf", ["ssv:Parameter k", "must be finite"]),
    ("Integer", "1.5", ["ssv:Parameter k", "whole number"]),
    ("Boolean", "maybe", ["ssv:Parameter k", "true, false"]),
    ("String", "x", ["k", "is Real"]),
])
def test_parameter_values_of_the_wrong_type(work, good_ssp, capsys, typ, value, names):
    root = ssd_of(good_ssp)
    p = _parameter(root, "g1", "k")
    for child in list(p):
        p.remove(child)
    etree.SubElement(p, f"{{{NS['ssv']}}}{typ}", value=value)
    check(capsys, work, with_ssd(good_ssp, work / "val.ssp", root), *names)


@pytest.mark.parametrize("factor, names", [("0", ["LinearTransformation@factor", "must not be 0"]),
                                           ("0.0", ["LinearTransformation@factor", "must not be 0"]),
                                           ("abc", ["LinearTransformation", "factor"]),
                                           ("nan", ["LinearTransformation", "factor"])])
def test_linear_transformation_factor(work, good_ssp, capsys, factor, names):
    root = ssd_of(good_ssp)
    root.find(f"ssd:Annotations/ssc:Annotation[@type='{ANNOTATION}']/slfm:Scenario", NS)
    conn = root.find("ssd:System/ssd:Connections/ssd:Connection[@endElement='g2']", NS)
    etree.SubElement(conn, f"{{{NS['ssc']}}}LinearTransformation", factor=factor, offset="0.0")
    check(capsys, work, with_ssd(good_ssp, work / "lt.ssp", root), *names)


def test_stop_time_not_a_number(work, good_ssp, capsys):
    root = ssd_of(good_ssp)
    root.find("ssd:DefaultExperiment", NS).set("stopTime", "soon")
    check(capsys, work, with_ssd(good_ssp, work / "stop.ssp", root), "stopTime")


# -- the annotation JSON --------------------------------------------------------------

def _src(doc):
    return doc["sources"]["integ.u"]


@pytest.mark.parametrize("edit, names", [
    (lambda d: "{not json", ["malformed JSON"]),
    (lambda d: "[1, 2]", ["must be a JSON object"]),
    (lambda d: {**d, "step": "abc"}, [".step", "finite number"]),
    (lambda d: {**d, "step": None}, [".step", "finite number"]),
    (lambda d: {**d, "step": 0.0}, ["experiment.step", "must be > 0"]),
    (lambda d: {**d, "evil": 1}, [".evil", "unknown key"]),
    (lambda d: {**d, "order": "g1"}, [".order", "list of names"]),
    (lambda d: {**d, "seed": 1.5}, [".seed", "JSON int"]),
    (lambda d: {**d, "seed": 2**40}, ["experiment.seed", "2**31-1"]),
    (lambda d: {**d, "record": {"variables": ["*.*"], "decimation": "x"}}, ["record.decimation", "integer"]),
    (lambda d: {**d, "record": {"variables": [1]}}, ["record.variables", "component.variable"]),
    (lambda d: {**d, "sources": {"integ.u": [1, 2]}}, ['sources."integ.u"', "JSON object"]),
    (lambda d: {**d, "sources": {"integ.u": {**_src(d), "type": "magic"}}}, ['sources."integ.u".type', "one of"]),
    (lambda d: {**d, "sources": {"integ.u": {**_src(d), "values": [None, 1.0]}}}, ['sources."integ.u".values']),
    (lambda d: {**d, "sources": {"integ.u": {**_src(d), "values": [1.0]}}}, ["has 1 entries"]),
    (lambda d: {**d, "maps": {"g1": {"y": {"name": "y", "factor": 0}}}}, ["maps.g1.y.factor", "must not be 0"]),
    (lambda d: {**d, "maps": {"g1": {"y": "y"}}}, ["maps.g1.y", "FMU's variable name"]),
    (lambda d: {**d, "maps": {"g1": []}}, ["maps.g1", "JSON object"]),
    (lambda d: {**d, "maps": {"g1": {"y": {"name": "nope"}}}}, ["has no variable 'nope'"]),
])
def test_annotation_refused(work, good_ssp, capsys, edit, names):
    check(capsys, work, with_annotation(good_ssp, work / "ann.ssp", edit), *names)


@pytest.mark.parametrize("spec", [
    {"type": "csv", "file": "/etc/passwd"},
    {"type": "csv", "file": "../secret.csv"},
    {"type": "csv", "file": "secret.csv"},
    {"type": "table", "times": [0.0], "values": [1.0], "file": "../secret.csv"},
])
def test_annotation_csv_source_is_not_read(work, good_ssp, capsys, spec):
    """A source path in an archive is neither followed nor shown."""
    bad = work / "sub" / "csv.ssp"
    bad.parent.mkdir()
    with_annotation(good_ssp, bad, lambda d: {**d, "sources": {"integ.u": spec}})
    line = check(capsys, work, bad, 'sources."integ.u".file', "never a file")
    assert spec["file"] not in line


def test_confined_csv_in_the_parser(work, tmp_path):
    """The parser's own guard: a scenario read from an archive names no file outside it."""
    from orchestrator.scenario import ScenarioError
    from orchestrator.scenario_file import parse_scenario

    text = ('[experiment]\nstop = 1.0\nstep = 0.5\n[components.a]\nfmu = "x.fmu"\n'
            '[sources]\n"a.u" = { type = "csv", file = "../secret.csv" }\n')
    inside = tmp_path / "unpacked"
    inside.mkdir()
    with pytest.raises(ScenarioError) as ei:
        parse_scenario(text, inside / "x.toml", confine=inside)
    assert "inside the archive" in str(ei.value) and "secret" not in str(ei.value)


# -- temporary files ---------------------------------------------------------------------

def _leftovers(tmp: Path) -> list[str]:
    return [p.name for p in tmp.glob("slfm_ssp_*")]


def test_run_of_an_archive_leaves_no_temporary_files(tmp_path, good_ssp):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    p = slfm("run", good_ssp, "--out", tmp_path / "o", "--quiet", env={"TMPDIR": str(tmp)})
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "o" / "chain.csv").is_file()
    assert _leftovers(tmp) == [] and list(tmp.iterdir()) == []


def test_refused_archive_leaves_no_temporary_files(tmp_path, good_ssp):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    bad = with_annotation(good_ssp, tmp_path / "bad.ssp", lambda d: {**d, "step": "abc"})
    p = slfm("run", bad, "--out", tmp_path / "o", env={"TMPDIR": str(tmp)})
    check_refusal(p.returncode, p.stderr, 2, names=["bad.ssp", "step"])
    assert list(tmp.iterdir()) == [] and not (tmp_path / "o").exists()


def test_check_of_an_archive_leaves_no_temporary_files(tmp_path, good_ssp):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    p = slfm("check", good_ssp, env={"TMPDIR": str(tmp)})
    assert p.returncode == 0, p.stderr
    assert list(tmp.iterdir()) == []


def test_annotation_nested_too_deeply(work, good_ssp, capsys):
    bad = with_annotation(good_ssp, work / "deep.ssp", lambda d: "[" * 100_000 + "]" * 100_000)
    check(capsys, work, bad, "malformed JSON", "nested too deeply")


@pytest.mark.parametrize("what", ["no value", "no name"])
def test_parameter_without_value_or_name(work, good_ssp, capsys, what):
    root = ssd_of(good_ssp)
    p = _parameter(root, "g1", "k")
    if what == "no value":
        for child in list(p):
            p.remove(child)
    else:
        del p.attrib["name"]
    check(capsys, work, with_ssd(good_ssp, work / "nov.ssp", root), "ssd:Component g1 ssv:Parameter",
          "no value of a known type" if what == "no value" else "has no name")
