"""``slfm export-fmu``: a group of a scenario's components as one FMI 2.0 co-simulation FMU.

Two containers (measured and compared in docs/interop.md): ours
(components/native/container/container.c, compiled at export), which steps
the members in the scenario's order with the master's semantics, and fmpy's
container FMU (fmpy.container_fmu), which delays every inside connection by a
step.  Either loads the member FMUs from its resources/ and moves values
between them.  The FMU's variables, each named ``<component>.<variable>``
with the member's unit:

- inputs: the members' inputs that the rest of the scenario drives (a
  connection from outside, or a source);
- outputs: the members' outputs that the rest reads or that the scenario records;
- parameters: the members' parameters the scenario sets, with the scenario's
  values as start values (so the FMU alone behaves as in the scenario).

The master steps the container as one component, at its first member's place
in the scenario's order; :func:`timing_changes` lists which connections that
(and, for fmpy's, the Jacobi inside) makes immediate or late.  Beside the FMU
the export writes the scenario of the rest plus the container
(``<out>.toml``), so that the two can be run and compared.
"""
from __future__ import annotations

import hashlib
import tempfile
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path

import attrs

from .interface import Wiring, to_fmu, wire
from .scenario import Scenario, ScenarioError
from .toml_text import toml_value


@dataclass
class Plan:
    members: list[str]
    inputs: list[tuple[str, str]]                 # (member, input) driven from outside
    outputs: list[tuple[str, str]]                # (member, output) read outside or recorded
    parameters: list[tuple[str, str, object]]     # (member, parameter, FMU value)
    inside: list[tuple[tuple[str, str], tuple[str, str]]]  # connections among members


def plan(sc: Scenario, wiring: Wiring, members: list[str]) -> Plan:
    """What the container holds and exposes; ScenarioError for a group it cannot hold."""
    known = list(sc.components)
    for m in members:
        if m not in sc.components:
            raise ScenarioError(sc.path, "--components", m, f"no component {m!r} in the scenario (it has: "
                                f"{', '.join(known)})")
    if len(set(members)) != len(members) or not members:
        raise ScenarioError(sc.path, "--components", ",".join(members), "name each component once")
    if set(members) == set(known):
        raise ScenarioError(sc.path, "--components", ",".join(members),
                            "leaves nothing outside: export a part of the scenario")
    for m in members:
        if sc.components[m].map:
            raise ScenarioError(sc.path, f"components.{m}.map", m,
                                "a mapped component cannot go into the container (it has no place for the map)")
        info = wiring.comps[m].info
        if info.fmi_version != "2.0":
            raise ScenarioError(sc.path, f"components.{m}.fmu", str(info.path),
                                "fmpy's FMI 2.0 container holds FMI 2.0 FMUs only")
    group = set(members)
    inputs, outputs, inside = [], [], []
    for c in sc.connections:
        for dst in c.dst:
            if c.src[0] in group and dst[0] in group:
                inside.append((c.src, dst))
            elif dst[0] in group:
                inputs.append(dst)
            elif c.src[0] in group and c.src not in outputs:
                outputs.append(c.src)
    for s in sc.sources:
        if s.target[0] in group:
            inputs.append(s.target)
    for comp, v in wiring.record:
        if comp in group and v.causality == "output" and (comp, v.name) not in outputs:
            outputs.append((comp, v.name))
    params = [(m, v.name, to_fmu(v, val)) for m in members for v, val, _ in wiring.comps[m].parameters]
    return Plan(list(members), _unique(inputs), outputs, params, inside)


def _unique(items):
    return list(dict.fromkeys(items))


def timing_changes(wiring: Wiring, p: Plan, container: str = "slfm") -> list[str]:
    """The scenario's connections whose delay the container changes, one line each.

    In the scenario a connection a -> b is immediate when a is stepped before b
    (Gauss-Seidel) and one step late otherwise (and always under Jacobi).  With
    the container, the group is stepped as one block at its first member's place;
    inside, ours keeps the members' order (Gauss-Seidel), fmpy's delays every
    connection."""
    sc = wiring.scenario
    jacobi = sc.experiment.ordering == "jacobi"
    group = set(p.members)
    order = wiring.order
    first = min(order.index(m) for m in group)
    new_order = [c for c in order[:first] if c not in group] + [c for c in order if c in group] + \
        [c for c in order[first:] if c not in group]

    def late(a, b, seq, inside=False):
        if inside and container == "fmpy":
            return True
        if jacobi and not (inside and container == "slfm"):
            return True
        return seq.index(a) >= seq.index(b)

    out = []
    for c in sc.connections:
        for dst in c.dst:
            a, b = c.src[0], dst[0]
            inside = a in group and b in group
            before, after = late(a, b, order), late(a, b, new_order, inside)
            if before != after:
                was, now = ("one step late", "immediate") if before else ("immediate", "one step late")
                where = "inside the container" if inside else "with the container"
                out.append(f"{a}.{c.src[1]} -> {b}.{dst[1]}: {was} in the scenario, {now} {where}")
    return out


def _variable(name, vr, causality, inner, start=None, variability=None):
    from fmpy.model_description import ModelVariable

    v = ModelVariable(name=name, valueReference=vr, type=inner.type, causality=causality,
                      variability=variability or inner.variability, description=inner.description)
    v.unit = inner.unit or (inner.declaredType.unit if inner.declaredType is not None else None)
    if causality == "output":
        v.initial = "calculated"
    elif start is not None:
        # as the modelDescription writes it (fmpy's container reads start values as text)
        v.start = ("true" if start else "false") if isinstance(start, bool) else repr(start)
        if causality == "parameter":
            v.initial = "exact"
    else:
        v.start = inner.start
    return v


CONTAINERS = ("slfm", "fmpy")


def export_fmu(sc: Scenario, members: list[str], out: Path, model_name: str = "Controller",
               container: str = "slfm") -> tuple[Path, Path, Plan]:
    """Write the container FMU ``out`` and the scenario ``out.with_suffix('.toml')``
    that runs it in place of the members.  ``container``: "slfm" (ours,
    components/native/container: the members in the scenario's order, as our
    master steps them) or "fmpy" (fmpy's container FMU: Jacobi inside)."""
    if container not in CONTAINERS:
        raise ScenarioError(sc.path, "--container", container, f"expected one of {', '.join(CONTAINERS)}")
    from fmpy import read_model_description
    from fmpy.container_fmu.config import Component

    wiring = wire(sc)
    p = plan(sc, wiring, members)
    if container == "slfm":  # stepped in the scenario's order, as the master would
        p.members = [c for c in wiring.order if c in p.members]
        members = p.members
    mds = {m: read_model_description(str(wiring.comps[m].info.path)) for m in members}
    comps = {m: Component(name=m, filename=Path(wiring.comps[m].info.path), modelDescription=mds[m])
             for m in members}
    inner = {m: {v.name: v for v in mds[m].modelVariables} for m in members}
    md = _description(sc, wiring, mds, model_name, container)
    mappings = _interface(md, p, comps, inner)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if container == "slfm":
        _write_slfm(md, p, mappings, inner, wiring, out)
    else:
        _write_fmpy(md, p, mappings, inner, comps, out)
    scenario_file = out.with_suffix(".toml")
    scenario_file.write_text(rest_scenario(sc, p, out, model_name.lower()))
    return out, scenario_file, p


def _description(sc: Scenario, wiring, mds: dict, model_name: str, container: str):
    """The container's modelDescription without its variables: names, the GUID (from the
    members' files), the fixed step and the experiment, the members' units."""
    from fmpy.model_description import CoSimulation, DefaultExperiment, ModelDescription

    members = list(mds)
    digest = hashlib.sha256()
    for m in members:
        digest.update(m.encode())
        digest.update(Path(wiring.comps[m].info.path).read_bytes())
    md = ModelDescription(fmiVersion="2.0", modelName=model_name, description=(
        f"{', '.join(members)} of scenario {sc.name}, one FMU ({container} container; docs/interop.md)"),
        generationTool="slfm export-fmu", variableNamingConvention="structured")
    md.guid = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"slfm:export:{digest.hexdigest()}")) + "}"
    md.instantiationToken = md.guid
    exp = sc.experiment
    md.coSimulation = CoSimulation(modelIdentifier="container_fmu" if container == "fmpy" else model_name)
    md.coSimulation.canHandleVariableCommunicationStepSize = False
    md.coSimulation.fixedInternalStepSize = exp.step
    md.defaultExperiment = DefaultExperiment(startTime=exp.start, stopTime=exp.stop, stepSize=exp.step)
    units = {}
    for m in members:
        for u in mds[m].unitDefinitions:
            units.setdefault(u.name, u)
    md.unitDefinitions = [units[k] for k in sorted(units)]
    return md


def _interface(md, p: Plan, comps: dict, inner: dict) -> dict:
    """The container's variables (time, then the plan's parameters, inputs and outputs)
    into ``md``; each one's member variable, by container variable."""
    from fmpy.model_description import ModelVariable, Unknown

    time = ModelVariable(name="time", valueReference=0, type="Real", causality="independent",
                         variability="continuous", description="simulation time")
    variables, mappings = [time], {}
    for causality, refs in (("parameter", p.parameters), ("input", p.inputs), ("output", p.outputs)):
        for m, name, *start in refs:   # a parameter's (member, name, value); a port's (member, name)
            v = _variable(f"{m}.{name}", len(variables), causality, inner[m][name], start=start[0] if start else None)
            variables.append(v)
            mappings[v] = [(comps[m], inner[m][name])]
    md.modelVariables = variables
    md.outputs = [Unknown(index=i + 1, variable=v) for i, v in enumerate(variables) if v.causality == "output"]
    md.initialUnknowns = list(md.outputs)
    return mappings


_TYPE_CODE = {"Real": "R", "Integer": "I", "Enumeration": "I", "Boolean": "B"}


def _write_slfm(md, p: Plan, mappings: dict, inner: dict, wiring: Wiring, out: Path) -> None:
    """Our container: components/native/container/container.c compiled, the members unzipped
    into resources/<member>/, resources/container.txt describing the rest."""
    import subprocess

    from fmpy.model_description import write_model_description

    from components.fmi.build import NATIVE_DIR, BuildError, _cc, _fmi_headers

    index = {m: i for i, m in enumerate(p.members)}
    lines = [f"members {len(p.members)}"]
    for m in p.members:
        info = wiring.comps[m].info
        if not m.isidentifier():
            raise ScenarioError(wiring.scenario.path, "--components", m, "a member's name must be an identifier")
        lines.append(f"member {m} {info.model_identifier} {info.guid}")
    lines.append(f"vars {len(mappings)}")
    for v in md.modelVariables[1:]:
        ((comp, iv),) = [(c.name, x) for c, x in mappings[v]]
        start = "-"
        if v.causality == "parameter" and v.start is not None:  # the scenario's value, the FMU's start
            start = {"true": "1", "false": "0"}.get(v.start, v.start)
            float(start)  # our own repr(); never a word
        lines.append(f"var {_TYPE_CODE[iv.type]} {index[comp]} {iv.valueReference} {start}")
    lines.append(f"links {len(p.inside)}")
    for s, d in p.inside:
        sv, dv = inner[s[0]][s[1]], inner[d[0]][d[1]]
        if _TYPE_CODE.get(sv.type) is None:
            raise ScenarioError(wiring.scenario.path, "connections", f"{s[0]}.{s[1]}", f"type {sv.type} cannot be moved")
        lines.append(f"link {_TYPE_CODE[sv.type]} {index[s[0]]} {sv.valueReference} {index[d[0]]} {dv.valueReference}")
    srcs = [NATIVE_DIR / "container" / "container.c", NATIVE_DIR / "fmi2" / "not_provided.c"]
    with tempfile.TemporaryDirectory(prefix="slfm_export_") as td:
        td = Path(td)
        so = td / f"{md.coSimulation.modelIdentifier}.so"
        cmd = [_cc(), "-shared", "-fPIC", "-O2", "-std=c99", "-fvisibility=hidden", f"-I{_fmi_headers()}",
               *map(str, srcs), "-o", str(so), "-ldl"]
        r = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if r.returncode != 0:
            raise BuildError(f"compiling the container failed:\n{' '.join(cmd)}\n{r.stderr}")
        write_model_description(md, td / "modelDescription.xml")
        with zipfile.ZipFile(td / "c.fmu", "w") as zf:
            zf.writestr("modelDescription.xml", (td / "modelDescription.xml").read_bytes())
            zf.writestr(f"binaries/linux64/{so.name}", so.read_bytes())
            for f in srcs:
                zf.writestr(f"sources/{f.name}", f.read_bytes())
            zf.writestr("resources/container.txt", "\n".join(lines) + "\n")
            for m in p.members:
                with zipfile.ZipFile(wiring.comps[m].info.path) as member:
                    for name in member.namelist():
                        if not name.endswith("/"):
                            zf.writestr(f"resources/{m}/{name}", member.read(name))
        _reproducible(td / "c.fmu", out)


def _write_fmpy(md, p: Plan, mappings: dict, inner: dict, comps: dict, out: Path) -> None:
    from fmpy.container_fmu import Configuration
    from fmpy.container_fmu.cli import create_container_fmu
    from fmpy.container_fmu.config import Connection

    def typed(v):  # fmpy 0.3.32 writes a connection's type as read; the container wants FMI 3.0's names
        return attrs.evolve(v, type={"Real": "Float64", "Integer": "Int32"}.get(v.type, v.type))

    conns = [Connection(startElement=comps[s[0]], startConnectors=[typed(inner[s[0]][s[1]])],
                        endElement=comps[d[0]], endConnectors=[typed(inner[d[0]][d[1]])]) for s, d in p.inside]
    config = Configuration(parallelDoStep=False, modelDescription=md, components=[comps[m] for m in p.members],
                           connections=conns, variableMappings=mappings)
    with tempfile.TemporaryDirectory(prefix="slfm_export_") as td:
        tmp = Path(td) / "fmu.fmu"
        (Path(td) / "tree").mkdir()  # fmpy empties it first
        create_container_fmu(config, Path(td) / "tree", tmp)
        _reproducible(tmp, out)


def _reproducible(src: Path, dst: Path) -> None:
    """The same members give the same bytes: fixed dates and order in the zip."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst.with_suffix(".tmp"), "w") as zout:
        for name in sorted(zin.namelist()):
            if name.endswith("/"):
                continue
            info = zipfile.ZipInfo(name, date_time=(2020, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            data = zin.read(name)
            zout.writestr(info, _model_structure(data) if name == "modelDescription.xml" else data)
    dst.with_suffix(".tmp").replace(dst)


def _model_structure(xml: bytes) -> bytes:
    """What fmpy 0.3.32's writer leaves out or adds: the ModelStructure's Outputs and
    InitialUnknowns (FMI 2.0 wants every output there), and canHandleMultipleSetPerTimeInstant,
    a Model Exchange attribute that some hosts (fmi-sim) refuse on a co-simulation FMU."""
    from xml.etree.ElementTree import SubElement, fromstring, tostring

    root = fromstring(xml)
    variables = list(root.find("ModelVariables"))
    for sv in variables:
        sv.attrib.pop("canHandleMultipleSetPerTimeInstant", None)
    ms = root.find("ModelStructure")
    for child in list(ms):
        ms.remove(child)
    ms.text = None
    outputs = [str(i) for i, sv in enumerate(variables, start=1) if sv.get("causality") == "output"]
    if outputs:
        for tag in ("Outputs", "InitialUnknowns"):
            sec = SubElement(ms, tag)
            for i in outputs:
                SubElement(sec, "Unknown", index=i)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + tostring(root, encoding="utf-8")


def rest_scenario(sc: Scenario, p: Plan, fmu: Path, name: str) -> str:
    """The scenario with the members replaced by the container ``name`` (values in SI, as read)."""
    group = set(p.members)

    def ref(comp, var):
        return f"{name}.{comp}.{var}" if comp in group else f"{comp}.{var}"

    exp = sc.experiment
    order = []
    for c in (exp.order or list(sc.components)):
        c = name if c in group else c
        if c not in order:
            order.append(c)
    lines = [f"# {sc.name} with {', '.join(p.members)} as one FMU ({fmu.name}), written by slfm export-fmu",
             "[experiment]", f"start = {exp.start!r}", f"stop = {exp.stop!r}", f"step = {exp.step!r}",
             f"ordering = {toml_value(exp.ordering)}", f"order = {toml_value(order)}"]
    if exp.seed is not None:
        lines.append(f"seed = {exp.seed!r}")
    lines += ["", f"[components.{name}]", f"fmu = {toml_value(str(fmu.resolve()))}"]
    for cname, c in sc.components.items():
        if cname in group:
            continue
        lines += ["", f"[components.{cname}]", f"fmu = {toml_value(str(Path(c.fmu).resolve()))}"]
        if c.parameters:
            lines.append(f"[components.{cname}.parameters]")
            lines += [f"{k} = {toml_value(v.value if hasattr(v, 'value') else v)}" for k, v in c.parameters.items()]
        if c.start:
            lines.append(f"[components.{cname}.start]")
            lines += [f"{k} = {toml_value(v.value if hasattr(v, 'value') else v)}" for k, v in c.start.items()]
    for c in sc.connections:
        dsts = [ref(*d) for d in c.dst if not (c.src[0] in group and d[0] in group)]
        if dsts:
            lines += ["", "[[connections]]", f"from = {toml_value(ref(*c.src))}",
                      f"to = {toml_value(dsts if len(dsts) > 1 else dsts[0])}"]
    lines += ["", "[sources]"]
    for s in sc.sources:
        lines.append(f'"{ref(*s.target)}" = ' + _source(s, sc.path))
    lines += ["", "[record]", f"variables = {toml_value([ref(c, v) for c, v in sc.record.patterns])}",
              f"decimation = {sc.record.decimation}", ""]
    return "\n".join(lines)


def _source(s, path) -> str:
    if s.type == "constant":
        return toml_value(s.value)
    if s.type == "table":
        return (f'{{ type = "table", times = {toml_value(list(s.times))}, values = {toml_value(list(s.values))}, '
                f'interpolation = "{s.interpolation}" }}')
    if s.type == "step":
        return f'{{ type = "step", time = {s.time!r}, before = {s.before!r}, after = {s.after!r} }}'
    raise ScenarioError(path, s.key, s.type, "export-fmu cannot rewrite a source of this type (constant, step and "
                        "table sources only)")

