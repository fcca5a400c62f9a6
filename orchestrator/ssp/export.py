"""SSP 1.0 export: a scenario as an ``.ssp`` archive (docs/orchestrator.md, "SSP").

What SSP 1.0 holds, and where our scenario goes:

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
import zipfile
from pathlib import Path

from lxml import etree

from ..interface import Wiring, to_fmu, wire
from ..scenario import Overrides, Scenario, ScenarioError
from ..scenario_file import load_scenario
from .names import ANNOTATION, NS, num, q, source_connector


def export_ssp(scenario, out, overrides: Overrides | None = None) -> Path:
    """Write ``out`` (.ssp) from a scenario path or :class:`Scenario`; returns the path."""
    if isinstance(scenario, Scenario):
        sc = scenario
        if overrides:
            from ..overrides import apply_overrides

            apply_overrides(sc, overrides)
    else:
        sc = load_scenario(scenario, overrides or None)
    w = wire(sc)
    out = Path(out)
    if out.suffix.lower() != ".ssp":
        raise ScenarioError("export-ssp", "out", str(out), "the archive's name must end in .ssp")
    resources = _resource_names(w)
    root = _ssd(sc, w, resources)
    xml = etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)
    from ..files import OutputError, atomic_write, check_output_file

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
    root = etree.Element(q("ssd", "SystemStructureDescription"),
                         nsmap={k: v for k, v in NS.items() if k != "slfm"},
                         version="1.0", name=sc.name)
    system = etree.SubElement(root, q("ssd", "System"), name=sc.name)
    varying = [(c, d) for c in w.order for d in w.comps[c].inputs if d.varying]
    if varying:
        conns = etree.SubElement(system, q("ssd", "Connectors"))
        for c, d in varying:
            con = etree.SubElement(conns, q("ssd", "Connector"), name=source_connector(c, d.var.name), kind="input")
            etree.SubElement(con, q("ssc", "Real"))
    elements = etree.SubElement(system, q("ssd", "Elements"))
    recorded_out = {(c, v.name) for c, v in w.record if v.causality == "output"}
    for name in w.order:
        _component(elements, sc, w.comps[name], resources[name][1], recorded_out)
    _connections(system, sc, w, varying)
    etree.SubElement(root, q("ssd", "DefaultExperiment"), startTime=num(exp.start), stopTime=num(exp.stop))
    anns = etree.SubElement(root, q("ssd", "Annotations"))
    ann = etree.SubElement(anns, q("ssc", "Annotation"), type=ANNOTATION)
    body = etree.SubElement(ann, q("slfm", "Scenario"), nsmap={"slfm": NS["slfm"]})
    body.text = json.dumps(_annotation(sc, w, varying), indent=1)
    return root


def _component(elements, sc: Scenario, cw, resource: str, recorded_out: set) -> None:
    """One ssd:Component: its connectors and its values (one inline ParameterSet)."""
    name = cw.name
    comp = etree.SubElement(elements, q("ssd", "Component"), name=name,
                            type="application/x-fmu-sharedlibrary", source=f"resources/{resource}")
    # connectors: what connections reference (SSP needs no others), plus the
    # recorded outputs, so a tool that records connectors records those
    ports = [d.var for d in cw.inputs if not d.constant]
    ports += [v for v in cw.outputs if (name, v.name) in recorded_out or _is_connected(sc, name, v.name)]
    if ports:
        cs = etree.SubElement(comp, q("ssd", "Connectors"))
        for v in ports:
            con = etree.SubElement(cs, q("ssd", "Connector"), name=_fmu_name(v), kind=v.causality)
            etree.SubElement(con, q("ssc", v.type if v.type in ("Real", "Integer", "Boolean", "String") else "Real"))
    values = [(v, to_fmu(v, val)) for v, val, _ in cw.parameters]
    values += [(v, to_fmu(v, val)) for v, val, _ in cw.start]
    values += [(d.var, to_fmu(d.var, d.source.value)) for d in cw.inputs if d.constant]
    if values:
        pb = etree.SubElement(etree.SubElement(comp, q("ssd", "ParameterBindings")), q("ssd", "ParameterBinding"))
        pv = etree.SubElement(pb, q("ssd", "ParameterValues"))
        ps = etree.SubElement(pv, q("ssv", "ParameterSet"), version="1.0", name=f"{name}_parameters")
        params = etree.SubElement(ps, q("ssv", "Parameters"))
        seen = {}
        for v, val in values:
            seen[_fmu_name(v)] = (v, val)   # a constant source overrides a start value, as in the master
        for fname, (v, val) in seen.items():
            p = etree.SubElement(params, q("ssv", "Parameter"), name=fname)
            etree.SubElement(p, q("ssv", v.type), value=_typed_text(v.type, val))


def _connections(system, sc: Scenario, w: Wiring, varying: list) -> None:
    """ssd:Connections: the scenario's (with their composed LinearTransformation where a
    mapped end converts), then the system inputs of the time-varying sources."""
    cons = etree.SubElement(system, q("ssd", "Connections"))
    vars_of = {n: cw.info.vars for n, cw in w.comps.items()}
    for conn in sc.connections:
        src = vars_of[conn.src[0]][conn.src[1]]
        for d in conn.dst:
            dst = vars_of[d[0]][d[1]]
            c = etree.SubElement(cons, q("ssd", "Connection"), startElement=conn.src[0], startConnector=_fmu_name(src),
                                 endElement=d[0], endConnector=_fmu_name(dst))
            if src.converts or dst.converts:
                # FMU-to-FMU: dst_fmu = (src.factor*src_fmu + src.offset - dst.offset) / dst.factor
                etree.SubElement(c, q("ssc", "LinearTransformation"), factor=num(src.factor / dst.factor),
                                 offset=num((src.offset - dst.offset) / dst.factor))
    for c, d in varying:
        etree.SubElement(cons, q("ssd", "Connection"), startConnector=source_connector(c, d.var.name),
                         endElement=c, endConnector=_fmu_name(d.var))
    if not len(cons):
        system.remove(cons)


def _is_connected(sc: Scenario, comp: str, var: str) -> bool:
    return any(c.src == (comp, var) for c in sc.connections)


def _typed_text(typ: str, val) -> str:
    if typ == "Real":
        return num(val)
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
