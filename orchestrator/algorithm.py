"""The co-simulation algorithm: initialisation and fixed-step stepping.

Initialisation (the same for both orderings)
    1. every FMU: instantiate, set parameters, fmi2SetupExperiment,
       fmi2EnterInitializationMode, set start values and constant sources;
    2. component by component in the Gauss-Seidel order: set the inputs whose
       driver already has values at t0 (a time-varying source, or an output of
       a component initialised before it), fmi2ExitInitializationMode, read
       its outputs.
    Our pythonfmu blocks compute their outputs only when they leave
    initialisation mode (their ``setup()``), so outputs read inside
    initialisation mode would be start values: hence each FMU exits before its
    outputs are read, and its downstream components are initialised after it
    with those outputs.  Along the order, values at t0 are therefore
    consistent; on a feedback loop, the input that closes the loop (driven by a
    component later in the order) keeps its start value at t0.

Stepping, on the grid t_k = t0 + k*h (k an integer, never ``t += h``)
    gauss-seidel: components in order; each takes its inputs just before its
        own step, so an input driven by a component earlier in the order sees
        that component's output at t_{k+1}; one driven by a component later in
        the order (or by itself) sees t_k: a one-step delay.
    jacobi: every input of every component is taken from the outputs at t_k
        before any component steps: every connection has a one-step delay.
    Sources are evaluated at t_k for the step [t_k, t_{k+1}] in both.

For speed, the per-step loop is generated as Python source once per run, with
every function pointer, ctypes array and index bound as a local and each
connection a scalar copy between two ctypes views of the value buffers (see
connections.py).  The master checks each returned status and, once per step,
every Real output it reads for NaN/inf (a dot product with zeros: NaN and
inf turn it into NaN).
"""
from __future__ import annotations

from array import array
from dataclasses import dataclass, field

import numpy as np

from .connections import Bus
from .interface import Wiring, to_contract, to_fmu
from .run_observers import Observer, Recorder
from .signals import grid_time
from .slave import Extracted, FmuCallError, FreshSlaves, Slave

CHUNK = 1000  # steps between observer calls


class RunFailure(Exception):
    """A run stopped by an FMU: the message names the FMU, the variable or call, and the time."""


@dataclass
class Outcome:
    status: str = "ok"
    error: str | None = None
    steps_done: int = 0
    parameters: dict = field(default_factory=dict)
    fmu_log: dict = field(default_factory=dict)
    interrupted: bool = False


class _Fail(Exception):
    def __init__(self, i: int, call: str, k: int, r: int, status: int = 3):
        super().__init__(call)
        self.i, self.call, self.k, self.r, self.status = i, call, k, r, status


def simulate(wiring: Wiring, observers: list[Observer] | None = None, chunk: int = CHUNK,
             slaves_from=None) -> tuple[Outcome, Recorder, Bus]:
    """Run the wired scenario; never raises for an FMU failure or Ctrl-C
    (status "failed" in the outcome, ``interrupted`` for Ctrl-C), always
    gives every FMU instance back to ``slaves_from`` (default
    :class:`FreshSlaves`: terminated and freed)."""
    pool = slaves_from if slaves_from is not None else FreshSlaves()
    exp = wiring.scenario.experiment
    bus = Bus(wiring)
    columns = [f"{c}.{v.name}" for c, v in wiring.record]
    rec = Recorder(columns, bus.record_slots, exp.n_steps, wiring.scenario.record.decimation)
    observers = list(observers or [])
    outcome = Outcome()
    extracted = Extracted()
    slaves: dict[str, Slave] = {}
    started = False
    try:
        try:
            for name in wiring.order:
                cw = wiring.comps[name]
                try:
                    s = pool.acquire(name, cw.info, extracted.get(cw.info.path))
                except FmuCallError:
                    raise
                except Exception as exc:  # noqa: BLE001 - fmpy raises plain Exception for an unloadable library
                    raise RunFailure(f"FMU {name} ({cw.info.path.name}): cannot load: {exc}") from None
                slaves[name] = s
            _initialise(wiring, bus, slaves)
            outcome.parameters = _parameters_used(wiring, slaves)
            rec.take(bus.out, 0)
            info = {"n_steps": exp.n_steps, "t0": exp.start, "h": exp.step, "columns": columns, "recorder": rec}
            for ob in observers:
                ob.started(info)
            started = True
            kernel = _compile(bus, slaves, wiring, rec)
            k = 0
            # inf * 0 in the finite check is expected to be NaN: no warning for it
            with np.errstate(invalid="ignore", over="ignore"):
                while k < exp.n_steps:
                    k_end = min(k + chunk, exp.n_steps)
                    rec.n = kernel(k, k_end, rec.n)
                    k = k_end
                    outcome.steps_done = k
                    t = grid_time(exp.start, exp.step, k)
                    for ob in observers:
                        ob.advanced(k - 1, t)
        except _Fail as f:
            rec.n = f.r
            outcome.steps_done = f.k
            raise RunFailure(_explain(f, bus, slaves, wiring, rec)) from None
        except FmuCallError as exc:
            raise RunFailure(f"{exc} (during initialisation at t = {exp.start!r} s)") from None
    except RunFailure as exc:
        outcome.status, outcome.error = "failed", str(exc)
    except KeyboardInterrupt:
        # the caller writes what was recorded, then re-raises
        t = grid_time(exp.start, exp.step, outcome.steps_done)
        outcome.status, outcome.error, outcome.interrupted = "failed", f"interrupted at t = {t!r} s", True
    finally:
        for s in slaves.values():
            if s.log:
                outcome.fmu_log[s.name] = list(s.log)
            pool.release(s)
        extracted.cleanup()
        if started or observers:
            for ob in observers:
                try:
                    ob.finished(outcome.status, outcome.error)
                except Exception:  # noqa: BLE001 - an observer must not hide the run's own result
                    pass
    return outcome, rec, bus


def _initialise(wiring: Wiring, bus: Bus, slaves: dict[str, Slave]) -> None:
    exp = wiring.scenario.experiment
    # the last step ends at t_0 + n*h, which may exceed the written stop time in
    # its last bit: an FMU that enforces its stop time must not refuse it
    stop = max(exp.stop, grid_time(exp.start, exp.step, exp.n_steps))
    for port in bus.ports:
        s, cw = slaves[port.name], wiring.comps[port.name]
        _set_grouped(s, [(v.type, v.vr, to_fmu(v, val)) for v, val, _ in cw.parameters])
        s.setup(exp.start, stop)
        s.enter_init()
        _set_grouped(s, port.constants)
    out = bus.out
    done: set[str] = set()
    for port in bus.ports:
        s, cw = slaves[port.name], wiring.comps[port.name]
        values = []
        for d in cw.inputs:
            if d.source is not None and d.source.type == "constant":
                continue
            if d.src is not None and d.src[0] not in done:
                continue  # closes a loop: keeps its start value at t0
            slot = bus.slot[d.src] if d.src is not None else bus.slot[("src", f"{port.name}.{d.var.name}")]
            values.append((d.var.type, d.var.vr, to_fmu(d.var, out[slot])))
        _set_grouped(s, values)
        s.exit_init()
        done.add(port.name)
        _read_outputs(s, port, bus)


def _set_grouped(s: Slave, items) -> None:
    by_type: dict[str, tuple[list, list]] = {}
    for typ, vr, val in items:
        vrs, vals = by_type.setdefault(typ, ([], []))
        vrs.append(vr)
        vals.append(int(val) if typ in ("Integer",) else (bool(val) if typ == "Boolean" else val))
    for typ, (vrs, vals) in by_type.items():
        s.set_values(typ, vrs, vals)


def _read_outputs(s: Slave, port, bus: Bus) -> None:
    if port.out_n:
        s.call("fmi2GetReal", s.getReal, port.out_vr, port.out_n, port.out_view)
        for sl, a, b in port.out_maps:
            bus.out[sl] = bus.out[sl] * a + b
    for attr, fn, what in (("int_out", s.getInteger, "fmi2GetInteger"), ("bool_out", s.getBoolean, "fmi2GetBoolean")):
        spec = getattr(port, attr)
        if spec:
            vr, buf, slots = spec
            s.call(what, fn, vr, len(slots), buf)
            for j, sl in enumerate(slots):
                bus.out[sl] = buf[j]


def _parameters_used(wiring: Wiring, slaves: dict[str, Slave]) -> dict:
    """Every parameter's value as the FMU reports it after initialisation."""
    used = {}
    for name, s in slaves.items():
        vals = {}
        params = [v for v in wiring.comps[name].info.vars.values() if v.causality == "parameter"]
        for typ in ("Real", "Integer", "Boolean", "String"):
            vs = [v for v in params if v.type == typ]
            try:
                got = s.get_values(typ, [v.vr for v in vs])
            except FmuCallError:
                got = [None] * len(vs)
            vals.update({v.name: to_contract(v, g) for v, g in zip(vs, got)})
        used[name] = vals
    return used


def _compile(bus: Bus, slaves: dict[str, Slave], wiring: Wiring, rec: Recorder):
    """The per-step loop as a Python function with everything bound to locals."""
    exp = wiring.scenario.experiment
    jacobi = wiring.scenario.experiment.ordering == "jacobi"
    env: dict = {"O": bus.out_c, "I": bus.inp_c, "t0": exp.start, "h": exp.step, "Fail": _Fail,
                 "Onp": bus.out, "slots": rec.slots,
                 "rows": rec.rows, "steps": rec.steps, "dec": rec.decimation}
    gathers: list[list[str]] = []
    calls: list[list[str]] = []
    for p in bus.ports:
        i, s = p.index, slaves[p.name]
        env[f"c{i}"] = s.c
        g: list[str] = [_move(d, src, p.in_maps.get(d)) for d, src in p.moves]
        body: list[str] = []
        def call(kind, what, *args, i=i, s=s):
            # the call's text is the slave's: FMI 2.0 and 3.0 differ in signatures
            text, bound = s.kernel_call(kind, i, *args)
            env.update(bound)
            return f"if (st := {text}) > 1: raise Fail({i}, {s.fmi_name(what)!r}, k, r, st)"
        if p.in_n:
            env.update({f"sr{i}": s.kernel_function("SetReal"), f"ivr{i}": p.in_vr, f"iv{i}": p.in_view})
            body.append(call("array", "SetReal", f"sr{i}", f"c{i}", f"ivr{i}", str(p.in_n), f"iv{i}"))
        for attr, fn, what in (("int_in", s.setInteger, "SetInteger"), ("bool_in", s.setBoolean, "SetBoolean")):
            spec = getattr(p, attr)
            if spec:
                vr, buf, pairs = spec
                env.update({f"{attr}_f{i}": fn, f"{attr}_vr{i}": vr, f"{attr}_b{i}": buf})
                conv = "int(O[{s}])" if attr == "int_in" else "int(O[{s}] != 0.0)"
                g += [f"{attr}_b{i}[{j}] = " + conv.format(s=sl) for j, sl in pairs]
                # FMI 3.0: the 2.0-shaped adapters (Booleans are converted, Integers rare)
                body.append(f"if (st := {attr}_f{i}(c{i}, {attr}_vr{i}, {len(pairs)}, {attr}_b{i})) > 1: "
                            f"raise Fail({i}, {s.fmi_name(what)!r}, k, r, st)")
        env[f"ds{i}"] = s.doStep
        body.append(call("step", "DoStep", f"ds{i}", f"c{i}"))
        if p.out_n:
            env.update({f"gr{i}": s.kernel_function("GetReal"), f"ovr{i}": p.out_vr, f"ov{i}": p.out_view})
            body.append(call("array", "GetReal", f"gr{i}", f"c{i}", f"ovr{i}", str(p.out_n), f"ov{i}"))
            body += [f"O[{sl}] = O[{sl}] * {a!r}" + (f" + {b!r}" if b else "") for sl, a, b in p.out_maps]
        for attr, fn, what in (("int_out", s.getInteger, "GetInteger"), ("bool_out", s.getBoolean, "GetBoolean")):
            spec = getattr(p, attr)
            if spec:
                vr, buf, slots = spec
                env.update({f"{attr}_f{i}": fn, f"{attr}_vr{i}": vr, f"{attr}_b{i}": buf})
                body.append(f"if (st := {attr}_f{i}(c{i}, {attr}_vr{i}, {len(slots)}, {attr}_b{i})) > 1: "
                            f"raise Fail({i}, {s.fmi_name(what)!r}, k, r, st)")
                body += [f"O[{sl}] = {attr}_b{i}[{j}]" for j, sl in enumerate(slots)]
        gathers.append(g)
        calls.append(body)
    lines = ["t = t0 + k * h"]
    if jacobi:
        for g in gathers:
            lines += g
        for body in calls:
            lines += body
    else:
        for g, body in zip(gathers, calls):
            lines += g + body
    lines.append("k1 = k + 1")
    # a source is one scalar copy from a flat array (array indexing is several
    # times cheaper per step than a numpy slice assignment)
    for j in range(bus.src_hi - bus.src_lo):
        env[f"S{j}"] = array("d", bus.series[:, j].tolist())
        lines.append(f"O[{bus.src_lo + j}] = S{j}[k1]")
    if bus.n_real_out:
        env["chk"] = bus.out[:bus.n_real_out].dot
        env["Z"] = np.zeros(bus.n_real_out)
        lines.append("if chk(Z) != 0.0: raise Fail(-1, 'non-finite', k, r)")
    lines += ["if k1 == nxt:",
              "    rows[r] = Onp[slots]",
              "    steps[r] = k1",
              "    r += 1",
              "    nxt += dec"]
    names = sorted(env)
    src = (f"def kernel(k_begin, k_end, r, {', '.join(f'{n}={n}' for n in names)}):\n"
           "    nxt = r * dec\n"
           "    for k in range(k_begin, k_end):\n"
           + "".join(f"        {ln}\n" for ln in lines)
           + "    return r\n")
    ns = dict(env)
    exec(compile(src, "<orchestrator kernel>", "exec"), ns)  # noqa: S102 - our own generated source
    kernel = ns["kernel"]
    kernel.source = src
    return kernel


def _move(d: int, src: int, conv) -> str:
    """One connection move; a mapped input gets the inverse of its map (floats
    as repr literals: exact, and no lookup per step)."""
    if conv is None:
        return f"I[{d}] = O[{src}]"
    a, b = conv
    return f"I[{d}] = (O[{src}] - {b!r}) / {a!r}" if b else f"I[{d}] = O[{src}] / {a!r}"


def _explain(f: _Fail, bus: Bus, slaves: dict[str, Slave], wiring: Wiring, rec: Recorder) -> str:
    exp = wiring.scenario.experiment
    t_k = grid_time(exp.start, exp.step, f.k)
    t_k1 = grid_time(exp.start, exp.step, f.k + 1)
    vals = bus.out[:bus.n_real_out]
    bad = np.flatnonzero(~np.isfinite(vals))
    if bad.size:
        # a non-finite output is the root cause even if a downstream FMU then refused it
        name = bus.names[bad[0]]
        comp, var = name.split(".", 1)
        stepped = f.i < 0 or wiring.order.index(comp) < f.i
        when = t_k1 if (f.i < 0 or stepped) else t_k
        if f.i < 0:
            rec.extra_row(bus.out, f.k + 1)
        msg = (f"FMU {comp} ({wiring.comps[comp].info.path.name}): output {var} = {float(vals[bad[0]])!r} "
               f"at t = {when!r} s")
        if bad.size > 1:
            msg += f" (also non-finite: {', '.join(bus.names[j] for j in bad[1:4])})"
        if f.i >= 0:
            msg += f"; then {bus.ports[f.i].name}: {f.call} failed"
        return msg
    p = bus.ports[f.i]
    s = slaves[p.name]
    s.state = "failed"
    detail = s.last_message()
    from .slave import STATUS

    label = s.api + (STATUS[f.status].capitalize() if 0 <= f.status < len(STATUS) else f"status {f.status}")
    return (f"FMU {p.name} ({wiring.comps[p.name].info.path.name}): {f.call} returned {label} "
            f"in the step from t = {t_k!r} s to {t_k1!r} s" + (f": {detail}" if detail else ""))
