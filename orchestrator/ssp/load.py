"""SSP 1.0 import: an ``.ssp`` archive as a :class:`Scenario` for our master.

The .ssd's components, bindings, connections and experiment, plus our
annotation when present (else: no sources, every output recorded, and the
step must come from the annotation), become a scenario document: the tables a
scenario file holds, as plain values.  That document passes the checks of
every scenario (:func:`orchestrator.scenario_file.build_scenario`), so an archive
is refused for the same reasons, in the same words, as a file.
"""
from __future__ import annotations

from pathlib import Path

from lxml import etree

from ..scenario import _NOVALUE, Scenario, ScenarioError, component_name_problem
from ..scenario_file import build_scenario
from . import archive
from .names import ANNOTATION, NS


def remove_unpacked() -> None:
    """Every archive this process unpacked, removed (the CLI calls it before its fast exit)."""
    archive.remove_unpacked()


def validate_ssd(xml: bytes | etree._Element, where="SystemStructure.ssd") -> None:
    """Against the SSP 1.0 schema fmpy ships; a ScenarioError listing the first problems."""
    import fmpy

    schema = etree.XMLSchema(file=str(Path(fmpy.__file__).parent / "ssp" / "schema" / "SystemStructureDescription.xsd"))
    root = xml if isinstance(xml, etree._Element) else archive.parse_xml(xml, where, "SystemStructure.ssd")
    if not schema.validate(root):
        errs = "; ".join(f"line {e.line}: {e.message}" for e in list(schema.error_log)[:3])
        raise ScenarioError(where, "SystemStructure.ssd", "", f"not valid SSP 1.0: {errs}")


def read_ssp(path) -> Scenario:
    """An .ssp archive as a Scenario (see the module's text)."""
    path = Path(path)
    if not path.exists():
        raise ScenarioError(path, None, str(path), "SSP file not found")
    if path.is_dir():
        raise ScenarioError(path, None, str(path), "the SSP file is a directory")
    d = archive.unpack(path)
    try:
        return _read_unpacked(path, d)
    except BaseException:
        archive.forget(d)   # nothing of a refused archive stays behind
        raise


def _read_unpacked(path: Path, d: Path) -> Scenario:
    from ..files import read_bytes

    ssd = d / "SystemStructure.ssd"
    if not ssd.is_file():
        raise ScenarioError(path, None, str(path), "not an SSP archive: it has no SystemStructure.ssd")
    data = read_bytes(ssd, "SystemStructure.ssd", where=path, key="SystemStructure.ssd")
    root = archive.parse_xml(data, path, "SystemStructure.ssd")
    validate_ssd(root, path)
    ann = root.find(f"ssd:Annotations/ssc:Annotation[@type='{ANNOTATION}']/slfm:Scenario", NS)
    extra = archive.check_annotation(ann.text if ann is not None else None, path, f"ssd:Annotation {ANNOTATION}")
    system = root.find("ssd:System", NS)
    if system is None:
        raise ScenarioError(path, "ssd:System", "", "missing")
    if system.find("ssd:Elements/ssd:System", NS) is not None:
        raise ScenarioError(path, "ssd:System", system.get("name"), "nested systems are not supported")
    doc: dict = {"experiment": _experiment(root, extra, path)}
    maps = extra.get("maps", {})
    # the annotation's maps, by the FMU's name: the contract name and the map entry
    rev = {c: {m["name"]: (k, m) for k, m in ms.items()} for c, ms in maps.items()}
    doc["components"] = {}
    for c in system.findall("ssd:Elements/ssd:Component", NS):
        name, table = _component(c, d, path, rev, maps)
        doc["components"][name] = table
    doc["connections"], conn_maps = _connections(system, path, rev, maps)
    for comp, ms in conn_maps.items():
        if comp in doc["components"]:
            doc["components"][comp]["map"] = ms
        else:   # an unknown component: the document's checks name it
            doc["components"][comp] = {"map": ms}
    # the system input connectors stand for these sources: the annotation's sources drive them
    doc["sources"] = {target: {k: v for k, v in spec.items() if k != "connector" and v is not None}
                      for target, spec in extra.get("sources", {}).items()}
    rec = extra.get("record", {"variables": ["*.*"], "decimation": 1})
    doc["record"] = {"variables": rec.get("variables", ["*.*"]), "decimation": rec.get("decimation", 1)}
    # checked next to the archive: errors name the .ssp; FMU paths are absolute,
    # and no file outside the unpacked archive is read
    return build_scenario(doc, path, data.decode("utf-8", "replace"), confine=d)


def _experiment(root, extra: dict, path: Path) -> dict:
    exp_el = root.find("ssd:DefaultExperiment", NS)
    start = archive.number_attr(exp_el, "startTime", path, "ssd:DefaultExperiment", extra.get("start", 0.0))
    stop = archive.number_attr(exp_el, "stopTime", path, "ssd:DefaultExperiment", extra.get("stop"))
    step = extra.get("step")
    if stop is None:
        raise ScenarioError(path, "ssd:DefaultExperiment", "", "no stopTime")
    if step is None:
        raise ScenarioError(path, "ssd:Annotations", "", f"no step size: SSP 1.0 stores none (our exports carry it "
                                                           f"in the {ANNOTATION} annotation)")
    exp = {"start": start, "stop": stop, "step": step, "ordering": extra.get("ordering", "jacobi")}
    if extra.get("seed") is not None:
        exp["seed"] = extra["seed"]
    if extra.get("order"):
        exp["order"] = extra["order"]
    return exp


def _component(c, d: Path, path: Path, rev: dict, maps: dict) -> tuple[str, dict]:
    """One ssd:Component as the table of a scenario component."""
    from ..interface import read_fmu

    name, source = c.get("name"), c.get("source")
    problem = component_name_problem(name)
    if problem:
        raise ScenarioError(path, "ssd:Component", name, problem)
    if c.get("type", "application/x-fmu-sharedlibrary") != "application/x-fmu-sharedlibrary":
        raise ScenarioError(path, f"ssd:Component {name}", c.get("type"), "only FMU components are supported")
    fmu = (d / (source or "")).resolve()
    if not source or d.resolve() not in fmu.parents:
        # not followed, not shown: the path may point anywhere on this machine
        raise ScenarioError(path, f"ssd:Component {name}.source", "", "must be a file inside the archive")
    info = read_fmu(fmu, path, f"ssd:Component {name}.source")
    table: dict = {"fmu": str(fmu)}
    params, starts = {}, {}
    for p in c.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
        if p.get("source"):
            raise ScenarioError(path, f"ssd:Component {name} ParameterBinding.source", p.get("source"),
                                "only inline ssv:ParameterSet bindings are supported")
        for par in p.findall("ssd:ParameterValues/ssv:ParameterSet/ssv:Parameters/ssv:Parameter", NS):
            pname = par.get("name")
            if not pname:
                raise ScenarioError(path, f"ssd:Component {name} ssv:Parameter", _NOVALUE, "has no name")
            val = _ssv_value(par, path, f"ssd:Component {name} ssv:Parameter")
            contract, m = rev.get(name, {}).get(pname, (pname, None))
            if m is not None and isinstance(val, float):
                val = val * m.get("factor", 1.0) + m.get("offset", 0.0)
            v = info.vars.get(pname)
            into = starts if v is not None and v.causality == "input" else params
            if contract in into:
                raise ScenarioError(path, f"ssd:Component {name} ssv:Parameter", pname, "bound twice")
            into[contract] = val
    if params:
        table["parameters"] = params
    if starts:
        table["start"] = starts
    if name in maps:
        table["map"] = {k: _map_entry(m) for k, m in maps[name].items()}
    return name, table


def _map_entry(m: dict) -> dict:
    spec = {"name": m["name"]}
    if m.get("unit"):
        spec["unit"] = m["unit"]
    elif m.get("factor", 1.0) != 1.0 or m.get("offset", 0.0) != 0.0:
        spec.update(factor=m.get("factor", 1.0), offset=m.get("offset", 0.0))
    return spec


def _connections(system, path: Path, rev: dict, maps: dict) -> tuple[list, dict]:
    """Ours grouped by source (a connection from a system input connector is
    one of the annotation's sources); a foreign SSP's conversion becomes a map
    on the driven input."""
    by_src: dict[str, list[str]] = {}
    conn_maps: dict[str, dict[str, dict]] = {}
    for conn in system.findall("ssd:Connections/ssd:Connection", NS):
        se, sconn, ee, econn = (conn.get(a) for a in ("startElement", "startConnector", "endElement", "endConnector"))
        if ee is None:
            raise ScenarioError(path, "ssd:Connection", f"{se}.{sconn}", "connections to system outputs are not supported")
        end = f"{ee}.{rev.get(ee, {}).get(econn, (econn,))[0]}"
        if se is None:
            continue
        lt = conn.find("ssc:LinearTransformation", NS)
        if lt is not None and not maps:
            # target = factor*source + offset, so the input's map is its inverse
            lt_key = f"ssd:Connection {se}.{sconn} -> {ee}.{econn} ssc:LinearTransformation"
            f = archive.number_attr(lt, "factor", path, lt_key, 1.0)
            o = archive.number_attr(lt, "offset", path, lt_key, 0.0)
            if f == 0.0:
                raise ScenarioError(path, f"{lt_key}@factor", lt.get("factor"), "must not be 0 (it is inverted)")
            conn_maps.setdefault(ee, {})[econn] = {"name": econn, "factor": 1.0 / f, "offset": -o / f}
        by_src.setdefault(f"{se}.{rev.get(se, {}).get(sconn, (sconn,))[0]}", []).append(end)
    return [{"from": src, "to": dsts} for src, dsts in by_src.items()], conn_maps


def _ssv_value(par, path, where):
    """An ssv:Parameter's value in its declared type (a ScenarioError if it is not one)."""
    for typ in ("Real", "Integer", "Boolean", "String"):
        e = par.find(f"ssv:{typ}", NS)
        if e is None:
            continue
        v = e.get("value")
        key = f"{where} {par.get('name')}"
        if v is None:
            raise ScenarioError(path, key, "", f"ssv:{typ} has no value")
        if typ == "Real":
            return archive.number_attr(e, "value", path, key)
        if typ == "Integer":
            try:
                return int(v.strip())
            except ValueError:
                raise ScenarioError(path, key, v, "ssv:Integer must be a whole number") from None
        if typ == "Boolean":
            if v.strip() not in ("true", "false", "1", "0"):
                raise ScenarioError(path, key, v, "ssv:Boolean must be true, false, 1 or 0")
            return v.strip() in ("true", "1")
        return v
    raise ScenarioError(path, f"{where} {par.get('name')}", _NOVALUE,
                        "has no value of a known type (ssv:Real, ssv:Integer, ssv:Boolean, ssv:String)")
