"""Moving values: the master's value buffers, laid out once before stepping.

Two float64 arrays hold every value the master moves:

``out``  slots ``[0, n_fmu)``: the Real outputs the master reads, each
         component's contiguous, so one ``fmi2GetReal`` fills them in place
         (the ctypes array handed to the FMU *is* a view of this buffer);
         then one slot per Integer/Boolean output read (a float copy), one
         per time-varying source (rewritten at every communication point),
         and one per constant (constant sources, start values of undriven
         inputs, kept so such inputs can be recorded).
``inp``  each component's Real inputs that change during the run (driven by
         a connection or a time-varying source), contiguous, so one
         ``fmi2SetReal`` sends them all.

A connection is then one pair (input index, output slot): moving it is a
scalar copy ``inp[i] = out[s]`` between two memoryviews of the buffers, the
cheapest move Python offers (no per-step allocation, dict lookup or numpy
call; a memoryview item costs a third less than a ctypes one).  Integer
and Boolean values travel through small per-component ``c_int`` arrays.
Inputs driven by a constant are set once, during initialisation.

A mapped variable (``components.<c>.map``) with a conversion costs one
multiply-add in the generated kernel: an output is converted in place right
after ``fmi2GetReal`` (``O[s] = O[s]*a + b``), so the buffer and every record
column hold contract (SI) values; an input's move becomes ``I[i] = (O[s] - b)/a``.

The bus is the one place that knows this layout: it builds every value's key
(:func:`output_key`, :func:`source_key`) and hands the algorithm each
component's part as a :class:`Stage` (the values set once, the initial
exchange's moves, the per-step kernel's move lines) and the lines after every
stage (sources, finite check); the FMI calls between the moves are the
slave's (slave.py), their order the algorithm's (algorithm.py).
"""
from __future__ import annotations

import ctypes
from array import array
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial

import numpy as np

from .interface import CompWiring, Driver, VarInfo, Wiring, to_fmu
from .signals import sample, time_grid


@dataclass
class Port:
    """Everything the stepping loop touches for one component."""

    name: str
    index: int
    # Real outputs read each step: value references and the out-slot range
    out_vr: ctypes.Array | None = None
    out_lo: int = 0
    out_n: int = 0
    out_view: ctypes.Array | None = None
    # Integer / Boolean outputs: (vr array, c_int buffer, out slots)
    int_out: tuple | None = None
    bool_out: tuple | None = None
    # Real inputs set each step: vr array, inp range, (inp index, out slot) pairs
    in_vr: ctypes.Array | None = None
    in_lo: int = 0
    in_n: int = 0
    in_view: ctypes.Array | None = None
    moves: list[tuple[int, int]] = field(default_factory=list)
    # mapped Real values: out slot -> (factor, offset) applied after reading;
    # inp index -> (factor, offset) inverted when moving
    out_maps: list[tuple[int, float, float]] = field(default_factory=list)
    in_maps: dict[int, tuple[float, float]] = field(default_factory=dict)
    # Integer / Boolean inputs set each step: (vr array, c_int buffer, [(buffer index, out slot)])
    int_in: tuple | None = None
    bool_in: tuple | None = None
    # set once in initialisation: [(type, vr, value)]
    constants: list[tuple[str, int, object]] = field(default_factory=list)
    # the driven (non-constant) inputs: (input, out slot of its driver, upstream component or None)
    driven: list[tuple[VarInfo, int, str | None]] = field(default_factory=list)


@dataclass
class Stage:
    """One component's part of a run, as the bus lays it out: the values set
    once, the initial exchange, the per-step kernel's moves.  The algorithm
    orders the stages and calls them; it binds no value itself."""

    port: Port
    parameters: list[tuple[str, int, object]]   # before fmi2SetupExperiment: (type, vr, FMU value)
    constants: list[tuple[str, int, object]]    # in initialisation mode
    gather: list[str]                           # the kernel's moves into its inputs
    scatter: dict[str, list[str]]               # by type, the moves out of its outputs once read
    inputs_at_t0: Callable[[set[str]], list]    # the driven inputs whose drivers are ready
    outputs_at_t0: Callable                     # from its slave, after it left initialisation mode
    # the gather's Real moves written elsewhere than into the input buffer: a function of the
    # input buffer's index gives the target (a slave that takes its inputs without fmi2SetReal)
    gather_into: Callable[[Callable[[int], str]], list[str]] | None = None


def output_key(comp: str, var: str) -> tuple[str, str]:
    """The key of an output's slot."""
    return comp, var


def source_key(comp: str, var: str) -> tuple[str, str]:
    """The key of the slot of the time-varying source that drives ``comp.var``."""
    return "src", f"{comp}.{var}"


def driver_key(comp: str, d: Driver) -> tuple[str, str]:
    """The key of the slot that drives a (non-constant) input."""
    return output_key(*d.src) if d.src is not None else source_key(comp, d.var.name)


def _number(start) -> float:
    """A start value as the float the value buffer holds (modelDescription
    starts may arrive as strings, Booleans as 'true'/'false')."""
    if start is None:
        return 0.0
    if isinstance(start, str):
        if start.strip().lower() in ("true", "false"):
            return 1.0 if start.strip().lower() == "true" else 0.0
        try:
            return float(start)
        except ValueError:
            return 0.0
    return float(start)


class Bus:
    def __init__(self, wiring: Wiring):
        exp = wiring.scenario.experiment
        self.wiring = wiring
        order, comps = wiring.order, wiring.comps
        self.slot: dict[tuple[str, str], int] = {}
        self.names: list[str] = []
        # Real outputs first, component by component, so the finite check is one slice
        for c in order:
            for v in comps[c].outputs:
                if v.type == "Real":
                    self._add(output_key(c, v.name), f"{c}.{v.name}")
        self.n_real_out = len(self.names)
        for c in order:
            for v in comps[c].outputs:
                if v.type in ("Integer", "Boolean"):
                    self._add(output_key(c, v.name), f"{c}.{v.name}")
        # time-varying sources, then constants
        self.src_lo = len(self.names)
        varying = [(c, d) for c in order for d in comps[c].inputs if d.varying]
        for c, d in varying:
            self._add(source_key(c, d.var.name), f"source->{c}.{d.var.name}")
        self.src_hi = n = len(self.names)
        const_values: list[float] = []
        self._const_slot: dict[tuple[str, str], int] = {}
        for c in order:
            cw = comps[c]
            driven = {d.var.name for d in cw.inputs}
            starts = {v.name: val for v, val, _ in cw.start}
            for d in cw.inputs:
                if d.constant:
                    self._const_slot[(c, d.var.name)] = n
                    const_values.append(float(d.source.value))
                    n += 1
            for v in cw.info.vars.values():
                if v.causality == "input" and v.name not in driven and v.type != "String":
                    self._const_slot[(c, v.name)] = n
                    const_values.append(_number(starts.get(v.name, v.start)))
                    n += 1
        self.n = n
        self.out = np.zeros(max(n, 1))
        self.out[self.src_hi:self.src_hi + len(const_values)] = const_values
        n_in = sum(1 for c in order for d in comps[c].inputs if d.var.type == "Real" and not d.constant)
        self.inp = np.zeros(max(n_in, 1))
        self.ports: list[Port] = []
        lo = 0
        for i, c in enumerate(order):
            p, lo = self._port(i, comps[c], lo)
            self.ports.append(p)
        # record columns: an output's slot, or the slot of whatever drives an input
        self.record_slots = np.array([self.driver_slot(c, v) for c, v in wiring.record], dtype=np.intp)
        self.record_columns = [f"{c}.{v.name}" for c, v in wiring.record]
        # last, once the layout is done: the sources on the whole grid (row k: every varying source at t_k)
        t = time_grid(exp.start, exp.step, exp.n_steps)
        self.series = np.empty((exp.n_steps + 1, self.src_hi - self.src_lo))
        for j, (_, d) in enumerate(varying):
            self.series[:, j] = sample(d.source, t, exp.step)
        if self.src_hi > self.src_lo:
            self.out[self.src_lo:self.src_hi] = self.series[0]

    def _add(self, key: tuple[str, str], name: str) -> None:
        self.slot[key] = len(self.names)
        self.names.append(name)

    def driver_slot(self, comp: str, v: VarInfo) -> int:
        """The slot that holds ``comp.v``: its own (an output), its driver's, or its constant."""
        if v.causality == "output":
            return self.slot[output_key(comp, v.name)]
        for d in self.wiring.comps[comp].inputs:
            if d.var.name == v.name and not d.constant:
                return self.slot[driver_key(comp, d)]
        return self._const_slot[(comp, v.name)]

    def _port(self, i: int, cw: CompWiring, lo: int) -> tuple[Port, int]:
        p = Port(cw.name, i)
        # start values first: a constant source on the same input overrides its start
        p.constants = [(v.type, v.vr, to_fmu(v, val)) for v, val, _ in cw.start]
        reals = [v for v in cw.outputs if v.type == "Real"]
        p.out_maps = [(self.slot[output_key(cw.name, v.name)], v.factor, v.offset) for v in reals if v.converts]
        if reals:
            p.out_lo = self.slot[output_key(cw.name, reals[0].name)]
            p.out_n = len(reals)
            p.out_vr = (ctypes.c_uint * p.out_n)(*[v.vr for v in reals])
            p.out_view = (ctypes.c_double * p.out_n).from_buffer(self.out, p.out_lo * 8)
        for typ, attr in (("Integer", "int_out"), ("Boolean", "bool_out")):
            vs = [v for v in cw.outputs if v.type == typ]
            if vs:
                setattr(p, attr, ((ctypes.c_uint * len(vs))(*[v.vr for v in vs]), (ctypes.c_int * len(vs))(),
                                  [self.slot[output_key(cw.name, v.name)] for v in vs]))
        real_in, int_in, bool_in = [], [], []
        for d in cw.inputs:
            if d.constant:
                p.constants.append((d.var.type, d.var.vr, to_fmu(d.var, d.source.value)))
                continue
            src_slot = self.slot[driver_key(cw.name, d)]
            p.driven.append((d.var, src_slot, d.src[0] if d.src is not None else None))
            {"Real": real_in, "Integer": int_in, "Boolean": bool_in}[d.var.type].append((d.var, src_slot))
        if real_in:
            p.in_lo, p.in_n = lo, len(real_in)
            p.in_vr = (ctypes.c_uint * p.in_n)(*[v.vr for v, _ in real_in])
            p.in_view = (ctypes.c_double * p.in_n).from_buffer(self.inp, lo * 8)
            p.moves = [(lo + j, s) for j, (_, s) in enumerate(real_in)]
            p.in_maps = {lo + j: (v.factor, v.offset) for j, (v, _) in enumerate(real_in) if v.converts}
            lo += p.in_n
        for lst, attr in ((int_in, "int_in"), (bool_in, "bool_in")):
            if lst:
                setattr(p, attr, ((ctypes.c_uint * len(lst))(*[v.vr for v, _ in lst]), (ctypes.c_int * len(lst))(),
                                  [(j, s) for j, (_, s) in enumerate(lst)]))
        return p, lo

    def real_output_names(self) -> list[str]:
        return self.names[: self.n_real_out]

    # -- every component's stage, handed to the algorithm ---------------------------
    def stages(self, env: dict) -> list[Stage]:
        """Per component in order, what the bus moves for it (the kernel's lines
        use the names bound in ``env``)."""
        # the kernel's moves through memoryviews of the buffers (a third cheaper per item than
        # the ctypes views, the same doubles); the FMI calls get the ctypes views (Port)
        env.update({"O": memoryview(self.out), "I": memoryview(self.inp)})
        stages = []
        for p in self.ports:
            cw = self.wiring.comps[p.name]
            stages.append(Stage(p, [(v.type, v.vr, to_fmu(v, val)) for v, val, _ in cw.parameters], p.constants,
                                self.gather_lines(p, env), self.scatter_lines(p, env),
                                partial(self.initial_inputs, p), partial(self.read_outputs, p=p),
                                partial(self.gather_lines, p, env)))
        return stages

    def initial_inputs(self, p: Port, ready: set[str]) -> list[tuple[str, int, object]]:
        """(type, vr, FMU value) of ``p``'s driven inputs whose driver has a value
        at t0: a source, or an output of a component in ``ready``."""
        return [(v.type, v.vr, to_fmu(v, self.out[slot])) for v, slot, up in p.driven
                if up is None or up in ready]

    def read_outputs(self, s, p: Port) -> None:
        """Every output ``p`` reads, from slave ``s`` into its slots (converted to contract values)."""
        if p.out_n:
            s.read_into("Real", p.out_vr, p.out_n, p.out_view)
            for sl, a, b in p.out_maps:
                self.out[sl] = self.out[sl] * a + b
        for typ, spec in (("Integer", p.int_out), ("Boolean", p.bool_out)):
            if spec:
                vr, buf, slots = spec
                s.read_into(typ, vr, len(slots), buf)
                for j, sl in enumerate(slots):
                    self.out[sl] = buf[j]

    # -- the per-step kernel's moves (names bound in ``env``) ------------------------
    def gather_lines(self, p: Port, env: dict, target: Callable[[int], str] | None = None) -> list[str]:
        """Into ``p``'s input buffers, from the slots that drive them (the Real ones into
        ``target(d)`` instead of ``I[d]``, if given)."""
        i = p.index
        lines = [_move(target(d) if target else f"I[{d}]", src, p.in_maps.get(d)) for d, src in p.moves]
        for name, spec, conv in (("int_in", p.int_in, "int(O[{s}])"), ("bool_in", p.bool_in, "int(O[{s}] != 0.0)")):
            if spec:
                env[f"{name}_b{i}"] = spec[1]
                lines += [f"{name}_b{i}[{j}] = " + conv.format(s=sl) for j, sl in spec[2]]
        return lines

    def scatter_lines(self, p: Port, env: dict) -> dict[str, list[str]]:
        """By type, the moves from ``p``'s output buffers into the slots, once
        the slave read that type: Reals converted in place, Integers and
        Booleans copied from their C int buffers."""
        i = p.index
        lines = {"Real": [f"O[{sl}] = O[{sl}] * {a!r}" + (f" + {b!r}" if b else "") for sl, a, b in p.out_maps]}
        for typ, name, spec in (("Integer", "int_out", p.int_out), ("Boolean", "bool_out", p.bool_out)):
            if spec:
                env[f"{name}_b{i}"] = spec[1]
                lines[typ] = [f"O[{sl}] = {name}_b{i}[{j}]" for j, sl in enumerate(spec[2])]
        return lines

    def source_lines(self, env: dict) -> list[str]:
        """Every time-varying source at t_{k+1}: one scalar copy from a flat array
        (array indexing is several times cheaper per step than a numpy slice assignment)."""
        lines = []
        for j in range(self.src_hi - self.src_lo):
            env[f"S{j}"] = array("d", self.series[:, j].tolist())
            lines.append(f"O[{self.src_lo + j}] = S{j}[k1]")
        return lines

    def finite_check_lines(self, env: dict) -> list[str]:
        """Every Real output finite (a dot product with zeros: NaN and inf make it NaN)."""
        if not self.n_real_out:
            return []
        env["chk"] = self.out[:self.n_real_out].dot
        env["Z"] = np.zeros(self.n_real_out)
        return ["if chk(Z) != 0.0: raise Fail(-1, 'non-finite', k, r)"]


def _move(dest: str, src: int, conv) -> str:
    """One connection move into ``dest``; a mapped input gets the inverse of its map (floats
    as repr literals: exact, and no lookup per step)."""
    if conv is None:
        return f"{dest} = O[{src}]"
    a, b = conv
    return f"{dest} = (O[{src}] - {b!r}) / {a!r}" if b else f"{dest} = O[{src}] / {a!r}"
