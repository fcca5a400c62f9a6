"""SSP 1.0 (System Structure and Parameterization): export a scenario as an
``.ssp`` archive, and read one back into a :class:`Scenario` for our master.

What SSP 1.0 holds, and where our scenario goes (docs/orchestrator.md, "SSP"):

- the FMUs: ``resources/<file>.fmu``, one ``ssd:Component`` each;
- parameters, start values and constant sources: one inline ``ssv:ParameterSet``
  per component (``ssd:ParameterBindings``), values in the FMU's own units;
- connections: ``ssd:Connections``; a connection between mapped variables
  carries the composed conversion as an ``ssc:LinearTransformation``;
- the time span: ``ssd:DefaultExperiment``.

SSP 1.0 has no step size, ordering, signal tables, record list or name map.
Those go into one annotation of our own (``ssc:Annotation
type="org.slfm.scenario"``) so that ``slfm run out.ssp`` reproduces the run
exactly; other tools see the FMUs, connections and parameters, plus one
system-level input connector per time-varying source (``<comp>_<var>``,
connected to the input it drives), which a tool can drive from outside.
"""
from __future__ import annotations

import json
import math
import zipfile
from pathlib import Path

from lxml import etree

from . import ssp_archive
from .interface import Wiring, to_fmu, wire
from .scenario import _NOVALUE, Scenario, ScenarioError, component_name_problem, load_scenario, parse_scenario

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "slfm": "urn:slfm:ssp-annotation:1",
}
ANNOTATION = "org.slfm.scenario"
SCHEMA_DIR = "fmpy/ssp/schema"


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


def _num(x) -> str:
    """A float as xs:double text that reads back to the same float."""
    return repr(float(x))


def source_connector(comp: str, var: str) -> str:
    return f"{comp}_{var}"


# -- export ------------------------------------------------------------------------
def export_ssp(scenario, out, overrides: dict | None = None) -> Path:
    """Write ``out`` (.ssp) from a scenario path or :class:`Scenario`; returns the path."""
    if isinstance(scenario, Scenario):
        sc = scenario
        if overrides:
            from .scenario import apply_overrides

            apply_overrides(sc, overrides)
    else:
        sc = load_scenario(scenario, {k: v for k, v in (overrides or {}).items() if v} or None)
    w = wire(sc)
    out = Path(out)
    if out.suffix.lower() != ".ssp":
        raise ScenarioError("export-ssp", "out", str(out), "the archive's name must end in .ssp")
    resources = _resource_names(w)
    root = _ssd(sc, w, resources)
    xml = etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)
    from .files import OutputError, atomic_write, check_output_file

    check_output_file(out, "export-ssp out")

    def write(f):
        with zipfile.ZipFile(f, "w", zipfile.ZIP_DEFLATED) as zf:
            zf.writestr("SystemStructure.ssd", xml)
            for src, name in sorted(set(resources.values()), key=lambda p: p[1]):
                # FMUs are zips already: stored, not compressed again
                zf.write(src, f"resources/{name}", compress_type=zipfile.ZIP_STORED)

    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(out, write)
    except OSError as exc:
        raise OutputError(f"cannot write {out}: {exc.strerror}; nothing was written") from None
    return out


def _resource_names(w: Wiring) -> dict[str, tuple[Path, str]]:
    """component -> (FMU file, its name under resources/); one copy per distinct file."""
    by_file: dict[Path, str] = {}
    used: set[str] = set()
    out = {}
    for name, cw in w.comps.items():
        path = cw.info.path.resolve()
        if path not in by_file:
            stem, n = path.stem, 1
            fname = path.name
            while fname in used:
                n += 1
                fname = f"{stem}_{n}.fmu"
            used.add(fname)
            by_file[path] = fname
        out[name] = (path, by_file[path])
    return out


def _fmu_name(v) -> str:
    return v.fmu_name or v.name


def _ssd(sc: Scenario, w: Wiring, resources) -> etree._Element:
    exp = sc.experiment
    root = etree.Element(_q("ssd", "SystemStructureDescription"),
                         nsmap={k: v for k, v in NS.items() if k != "slfm"},
                         version="1.0", name=sc.name)
    system = etree.SubElement(root, _q("ssd", "System"), name=sc.name)
    varying = [(c, d) for c in w.order for d in w.comps[c].inputs
               if d.source is not None and d.source.type != "constant"]
    if varying:
        conns = etree.SubElement(system, _q("ssd", "Connectors"))
        for c, d in varying:
            con = etree.SubElement(conns, _q("ssd", "Connector"), name=source_connector(c, d.var.name), kind="input")
            etree.SubElement(con, _q("ssc", "Real"))
    elements = etree.SubElement(system, _q("ssd", "Elements"))
    recorded_out = {(c, v.name) for c, v in w.record if v.causality == "output"}
    for name in w.order:
        cw = w.comps[name]
        comp = etree.SubElement(elements, _q("ssd", "Component"), name=name,
                                type="application/x-fmu-sharedlibrary", source=f"resources/{resources[name][1]}")
        # connectors: what connections reference (SSP needs no others), plus the
        # recorded outputs, so a tool that records connectors records those
        ports = [d.var for d in cw.inputs if d.src is not None or d.source.type != "constant"]
        ports += [v for v in cw.outputs if (name, v.name) in recorded_out or _is_connected(sc, name, v.name)]
        if ports:
            cs = etree.SubElement(comp, _q("ssd", "Connectors"))
            for v in ports:
                con = etree.SubElement(cs, _q("ssd", "Connector"), name=_fmu_name(v), kind=v.causality)
                etree.SubElement(con, _q("ssc", v.type if v.type in ("Real", "Integer", "Boolean", "String") else "Real"))
        values = [(v, to_fmu(v, val)) for v, val, _ in cw.parameters]
        values += [(v, to_fmu(v, val)) for v, val, _ in cw.start]
        values += [(d.var, to_fmu(d.var, d.source.value)) for d in cw.inputs
                   if d.source is not None and d.source.type == "constant"]
        if values:
            pb = etree.SubElement(etree.SubElement(comp, _q("ssd", "ParameterBindings")), _q("ssd", "ParameterBinding"))
            pv = etree.SubElement(pb, _q("ssd", "ParameterValues"))
            ps = etree.SubElement(pv, _q("ssv", "ParameterSet"), version="1.0", name=f"{name}_parameters")
            params = etree.SubElement(ps, _q("ssv", "Parameters"))
            seen = {}
            for v, val in values:
                seen[_fmu_name(v)] = (v, val)   # a constant source overrides a start value, as in the master
            for fname, (v, val) in seen.items():
                p = etree.SubElement(params, _q("ssv", "Parameter"), name=fname)
                etree.SubElement(p, _q("ssv", v.type), value=_typed_text(v.type, val))
    cons = etree.SubElement(system, _q("ssd", "Connections"))
    vars_of = {n: cw.info.vars for n, cw in w.comps.items()}
    for conn in sc.connections:
        src = vars_of[conn.src[0]][conn.src[1]]
        for d in conn.dst:
            dst = vars_of[d[0]][d[1]]
            c = etree.SubElement(cons, _q("ssd", "Connection"), startElement=conn.src[0], startConnector=_fmu_name(src),
                                 endElement=d[0], endConnector=_fmu_name(dst))
            if src.converts or dst.converts:
                # FMU-to-FMU: dst_fmu = (src.factor*src_fmu + src.offset - dst.offset) / dst.factor
                etree.SubElement(c, _q("ssc", "LinearTransformation"), factor=_num(src.factor / dst.factor),
                                 offset=_num((src.offset - dst.offset) / dst.factor))
    for c, d in varying:
        etree.SubElement(cons, _q("ssd", "Connection"), startConnector=source_connector(c, d.var.name),
                         endElement=c, endConnector=_fmu_name(d.var))
    if not len(cons):
        system.remove(cons)
    etree.SubElement(root, _q("ssd", "DefaultExperiment"), startTime=_num(exp.start), stopTime=_num(exp.stop))
    anns = etree.SubElement(root, _q("ssd", "Annotations"))
    ann = etree.SubElement(anns, _q("ssc", "Annotation"), type=ANNOTATION)
    body = etree.SubElement(ann, _q("slfm", "Scenario"), nsmap={"slfm": NS["slfm"]})
    body.text = json.dumps(_annotation(sc, w, varying), indent=1)
    return root


def _is_connected(sc: Scenario, comp: str, var: str) -> bool:
    return any(c.src == (comp, var) for c in sc.connections)


def _typed_text(typ: str, val) -> str:
    if typ == "Real":
        return _num(val)
    if typ == "Integer":
        return str(int(val))
    if typ == "Boolean":
        return "true" if val else "false"
    return str(val)


def _annotation(sc: Scenario, w: Wiring, varying) -> dict:
    """What SSP 1.0 cannot say: the step, the ordering, the sources, the record list, the maps."""
    exp = sc.experiment
    sources = {}
    for c, d in varying:
        s = d.source
        if s.type == "step":
            spec = {"type": "step", "time": s.time, "before": s.before, "after": s.after}
        else:  # a CSV file travels as its table
            spec = {"type": "table", "times": list(s.times), "values": list(s.values), "interpolation": s.interpolation}
        spec["connector"] = source_connector(c, d.var.name)
        sources[f"{c}.{d.var.name}"] = spec
    maps = {name: {k: {"name": e.fmu_name, "factor": e.factor, "offset": e.offset, "unit": e.unit}
                   for k, e in comp.map.items()}
            for name, comp in sc.components.items() if comp.map}
    return {"format": 1, "step": exp.step, "start": exp.start, "stop": exp.stop, "ordering": exp.ordering,
            "order": exp.order, "seed": exp.seed, "sources": sources, "maps": maps,
            "record": {"variables": [f"{c}.{v}" for c, v in sc.record.patterns],
                       "decimation": sc.record.decimation},
            "scenario": str(sc.path)}


# -- import ------------------------------------------------------------------------
def remove_unpacked() -> None:
    """Every archive this process unpacked, removed (the CLI calls it before its fast exit)."""
    ssp_archive.remove_unpacked()


def validate_ssd(xml: bytes | etree._Element, where="SystemStructure.ssd") -> None:
    """Against the SSP 1.0 schema fmpy ships; a ScenarioError listing the first problems."""
    import fmpy

    schema = etree.XMLSchema(file=str(Path(fmpy.__file__).parent / "ssp" / "schema" / "SystemStructureDescription.xsd"))
    root = xml if isinstance(xml, etree._Element) else ssp_archive.parse_xml(xml, where, "SystemStructure.ssd")
    if not schema.validate(root):
        errs = "; ".join(f"line {e.line}: {e.message}" for e in list(schema.error_log)[:3])
        raise ScenarioError(where, "SystemStructure.ssd", "", f"not valid SSP 1.0: {errs}")


def read_ssp(path) -> Scenario:
    """An .ssp archive as a Scenario: the .ssd's components, bindings, connections
    and experiment, plus our annotation when present (else: no sources, every
    output recorded, and the step must come from the annotation)."""
    path = Path(path)
    if not path.exists():
        raise ScenarioError(path, None, str(path), "SSP file not found")
    if path.is_dir():
        raise ScenarioError(path, None, str(path), "the SSP file is a directory")
    d = ssp_archive.unpack(path)
    try:
        return _read_unpacked(path, d)
    except BaseException:
        ssp_archive.forget(d)   # nothing of a refused archive stays behind
        raise


def _read_unpacked(path: Path, d: Path) -> Scenario:
    from .files import read_bytes

    ssd = d / "SystemStructure.ssd"
    if not ssd.is_file():
        raise ScenarioError(path, None, str(path), "not an SSP archive: it has no SystemStructure.ssd")
    root = ssp_archive.parse_xml(read_bytes(ssd, "SystemStructure.ssd", where=path, key="SystemStructure.ssd"),
                                 path, "SystemStructure.ssd")
    validate_ssd(root, path)
    where = f"ssd:Annotation {ANNOTATION}"
    ann = root.find(f"ssd:Annotations/ssc:Annotation[@type='{ANNOTATION}']/slfm:Scenario", NS)
    extra = ssp_archive.check_annotation(ann.text if ann is not None else None, path, where)
    system = root.find("ssd:System", NS)
    if system is None:
        raise ScenarioError(path, "ssd:System", "", "missing")
    if system.find("ssd:Elements/ssd:System", NS) is not None:
        raise ScenarioError(path, "ssd:System", system.get("name"), "nested systems are not supported")
    exp_el = root.find("ssd:DefaultExperiment", NS)
    start = ssp_archive.number_attr(exp_el, "startTime", path, "ssd:DefaultExperiment", extra.get("start", 0.0))
    stop = ssp_archive.number_attr(exp_el, "stopTime", path, "ssd:DefaultExperiment", extra.get("stop"))
    step = extra.get("step")
    if stop is None:
        raise ScenarioError(path, "ssd:DefaultExperiment", "", "no stopTime")
    if step is None:
        raise ScenarioError(path, "ssd:Annotations", "", f"no step size: SSP 1.0 stores none (our exports carry it "
                                                           f"in the {ANNOTATION} annotation)")
    maps = extra.get("maps", {})
    lines = ["[experiment]", f"start = {_toml(start)}", f"stop = {_toml(stop)}", f"step = {_toml(step)}",
             f"ordering = {_toml(extra.get('ordering', 'jacobi'))}"]
    if extra.get("order"):
        lines.append(f"order = {_toml(extra['order'])}")
    from .interface import read_fmu

    rev: dict[str, dict[str, tuple[str, dict]]] = {c: {m["name"]: (k, m) for k, m in ms.items()} for c, ms in maps.items()}
    conn_maps: dict[str, dict[str, dict]] = {}
    components = system.findall("ssd:Elements/ssd:Component", NS)
    for c in components:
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
        lines += ["", f"[components.{_key(name)}]", f"fmu = {_toml(str(fmu))}"]
        params, starts = [], []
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
                (starts if v is not None and v.causality == "input" else params).append((contract, val))
        for table, items in (("parameters", params), ("start", starts)):
            if items:
                lines += [f"[components.{_key(name)}.{table}]"] + [f"{_key(k)} = {_toml(v)}" for k, v in items]
        if name in maps:
            lines.append(f"[components.{_key(name)}.map]")
            for k, m in maps[name].items():
                spec = {"name": m["name"]}
                if m.get("unit"):
                    spec["unit"] = m["unit"]
                elif m.get("factor", 1.0) != 1.0 or m.get("offset", 0.0) != 0.0:
                    spec.update(factor=m.get("factor", 1.0), offset=m.get("offset", 0.0))
                lines.append(f"{_key(k)} = {_toml(spec)}")
    # connections: ours grouped by source; a system input connector is a source
    by_src: dict[str, list[str]] = {}
    sys_inputs = {}
    for conn in system.findall("ssd:Connections/ssd:Connection", NS):
        se, sconn, ee, econn = (conn.get(a) for a in ("startElement", "startConnector", "endElement", "endConnector"))
        if ee is None:
            raise ScenarioError(path, "ssd:Connection", f"{se}.{sconn}", "connections to system outputs are not supported")
        end = f"{ee}.{rev.get(ee, {}).get(econn, (econn,))[0]}"
        if se is None:
            sys_inputs[sconn] = end
            continue
        lt = conn.find("ssc:LinearTransformation", NS)
        if lt is not None and not maps:
            # a foreign SSP's conversion: a map on the driven input (target = factor*source + offset)
            lt_key = f"ssd:Connection {se}.{sconn} -> {ee}.{econn} ssc:LinearTransformation"
            f = ssp_archive.number_attr(lt, "factor", path, lt_key, 1.0)
            o = ssp_archive.number_attr(lt, "offset", path, lt_key, 0.0)
            if f == 0.0:
                raise ScenarioError(path, f"{lt_key}@factor", lt.get("factor"), "must not be 0 (it is inverted)")
            conn_maps.setdefault(ee, {})[econn] = {"name": econn, "factor": 1.0 / f, "offset": -o / f}
        by_src.setdefault(f"{se}.{rev.get(se, {}).get(sconn, (sconn,))[0]}", []).append(end)
    for comp, ms in conn_maps.items():
        lines.append(f"[components.{_key(comp)}.map]")
        lines += [f"{_key(k)} = {_toml(m)}" for k, m in ms.items()]
    for src, dsts in by_src.items():
        lines += ["", "[[connections]]", f"from = {_toml(src)}", f"to = {_toml(dsts)}"]
    sources = extra.get("sources", {})
    if sources:
        lines += ["", "[sources]"]
        for target, spec in sources.items():
            spec = {k: v for k, v in spec.items() if k != "connector"}
            lines.append(f"{_toml(target)} = {_toml(spec)}")
    rec = extra.get("record", {"variables": ["*.*"], "decimation": 1})
    lines += ["", "[record]", f"variables = {_toml(rec.get('variables', ['*.*']))}",
              f"decimation = {_toml(rec.get('decimation', 1))}"]
    if extra.get("seed") is not None:
        lines.insert(5, f"seed = {_toml(extra['seed'])}")
    text = "\n".join(lines) + "\n"
    # parsed next to the archive: errors name the .ssp; FMU paths are absolute,
    # and no file outside the unpacked archive is read
    return parse_scenario(text, path, confine=d)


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
            return ssp_archive.number_attr(e, "value", path, key)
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


def _key(name: str) -> str:
    return name if name.replace("_", "a").replace("-", "a").isalnum() else json.dumps(name)


def _toml(v) -> str:
    """A value in TOML (numbers, booleans, strings, lists, inline tables)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("nan" if math.isnan(v) else ("inf" if v > 0 else "-inf"))
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_key(k)} = {_toml(x)}" for k, x in v.items() if x is not None) + " }"
    raise TypeError(type(v))


# -- the cross-check with fmpy's own SSP master ------------------------------------
def fmpy_simulate(path, compensate_input_delay: bool = True, our_initialisation: bool = False,
                  grid_time: bool = False, stop: float | None = None):
    """Run an exported .ssp with ``fmpy.ssp.simulation.simulate_ssp``.

    fmpy reads neither the DefaultExperiment nor the ParameterBindings, so both
    are passed in: the experiment from the .ssd (and our step), the bindings as
    one ParameterSet with names ``comp.var`` (fmpy's form).  Time-varying
    sources drive our system input connectors through fmpy's ``input``
    callables; fmpy moves a system input to the component only in the
    connection pass after the step, one step late, so with
    ``compensate_input_delay`` the callable returns the source at t + h.

    fmpy starts every connector at 0.0 and leaves initialisation mode without
    setting inputs, so the first step of every connected input sees 0.0.  With
    ``our_initialisation`` each FMU, just before fmi2ExitInitializationMode,
    gets its inputs from the connectors and, after it, its outputs are moved
    along the connections: our master's initial exchange (algorithm.py), in
    the .ssd's element order, which is our Gauss-Seidel order.

    fmpy advances time as ``time += step_size``; with ``grid_time`` each
    fmi2DoStep gets the grid point t0 + k*h instead (the rounding of the
    accumulated time moves a trajectory's transition across a grid point).
    ``stop`` shortens the run.

    Returns (fmpy's structured array, the Scenario read back)."""
    from unittest import mock

    import numpy as np
    from fmpy.fmi2 import FMU2Slave
    from fmpy.ssp import simulation
    from fmpy.ssp.ssd import Parameter, ParameterSet, read_ssd

    from .signals import sample

    path = Path(path)
    sc = read_ssp(path)
    exp = sc.experiment
    ssd = read_ssd(str(path))
    pset = ParameterSet(name="bindings")
    for comp in ssd.system.elements:
        for b in getattr(comp, "parameterBindings", []):
            for ps in b.parameterValues:
                for p in ps.parameters:
                    pset.parameters.append(Parameter(name=f"{comp.name}.{p.name}", type=p.type, value=p.value))
    extra_sources = {s.target: s for s in sc.sources if s.type != "constant"}
    shift = exp.step if compensate_input_delay else 0.0

    def driver(src):
        return lambda t: float(sample(src, np.array([t + shift]), exp.step)[0])

    inputs = {source_connector(*target): driver(s) for target, s in extra_sources.items()}
    run = dict(ssp_filename=str(path), start_time=exp.start, stop_time=exp.stop if stop is None else stop,
               step_size=exp.step, parameter_set=pset, input=inputs)
    from .slave import Extracted

    extracted = Extracted()

    def extract(filename, *args, **kwargs):
        # FMU directories kept for the process, as our master keeps them: fmpy
        # deletes an FMU's directory after the run while pythonfmu's package
        # stays imported from it, and the next pythonfmu FMU then fails (slave.Extracted)
        if str(filename).endswith(".fmu"):
            return extracted.get(Path(filename))
        return orig_extract(filename, *args, **kwargs)

    def free_fmu(component):
        component.fmu.terminate()
        component.fmu.freeInstance()

    orig_extract = simulation.extract
    keep = (mock.patch.object(simulation, "extract", extract), mock.patch.object(simulation, "free_fmu", free_fmu))
    if not (our_initialisation or grid_time):
        with keep[0], keep[1]:
            return simulation.simulate_ssp(**run), sc
    comps: dict[str, object] = {}
    pairs: list = []

    def find_components(system):
        found = orig_find(system)
        comps.update({c.name: c for c in found})
        return found

    def get_connections(system):
        got = orig_conns(system)
        pairs[:] = got
        return got

    def Slave(**kwargs):
        # an instance attribute, not a subclass: fmpy binds its C functions per class
        fmu = FMU2Slave(**kwargs)
        plain_exit, plain_step = fmu.exitInitializationMode, fmu.doStep
        if grid_time:
            def on_grid(currentCommunicationPoint, communicationStepSize, noSetFMUStatePriorToCurrentPoint=True):
                k = round((currentCommunicationPoint - exp.start) / exp.step)
                return plain_step(exp.start + k * exp.step, communicationStepSize, noSetFMUStatePriorToCurrentPoint)

            fmu.doStep = on_grid
        if not our_initialisation:
            return fmu

        def exit_initialisation():
            comp = comps[fmu.instanceName]
            for c in comp.connectors:
                if c.kind == "input":
                    simulation.set_value(comp, c.name, c.value)
            status = plain_exit()
            for c in comp.connectors:
                if c.kind == "output":
                    c.value = simulation.get_value(comp, c.name)
            for a, b in pairs:
                if a.parent.parent is None:   # a system input: the source at t0, as our master sets it
                    a.value = at_t0[a.name]
                b.value = a.value
            return status

        fmu.exitInitializationMode = exit_initialisation
        return fmu

    at_t0 = {source_connector(*target): float(sample(src, np.array([exp.start]), exp.step)[0])
             for target, src in extra_sources.items()}
    orig_find, orig_conns = simulation.find_components, simulation.get_connections
    with keep[0], keep[1], mock.patch.object(simulation, "find_components", find_components), \
            mock.patch.object(simulation, "get_connections", get_connections), \
            mock.patch.object(simulation, "FMU2Slave", Slave):
        return simulation.simulate_ssp(**run), sc
