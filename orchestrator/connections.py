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
scalar copy ``inp[i] = out[s]`` between two ctypes views, the cheapest move
Python offers (no per-step allocation, dict lookup or numpy call).  Integer
and Boolean values travel through small per-component ``c_int`` arrays.
Inputs driven by a constant are set once, during initialisation.

A mapped variable (``components.<c>.map``) with a conversion costs one
multiply-add in the generated kernel: an output is converted in place right
after ``fmi2GetReal`` (``O[s] = O[s]*a + b``), so the buffer and every record
column hold contract (SI) values; an input's move becomes ``I[i] = (O[s] - b)/a``.
"""
from __future__ import annotations

import ctypes
from dataclasses import dataclass, field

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
    # (input VarInfo, out slot, upstream component) of connected inputs, for the initial exchange
    connected: list[tuple[VarInfo, int, str]] = field(default_factory=list)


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
        order = wiring.order
        comps = wiring.comps
        slot: dict[tuple[str, str], int] = {}
        names: list[str] = []
        # Real outputs first, component by component, so the finite check is one slice
        n = 0
        for c in order:
            for v in comps[c].outputs:
                if v.type == "Real":
                    slot[(c, v.name)] = n
                    names.append(f"{c}.{v.name}")
                    n += 1
        self.n_real_out = n
        for c in order:
            for v in comps[c].outputs:
                if v.type in ("Integer", "Boolean"):
                    slot[(c, v.name)] = n
                    names.append(f"{c}.{v.name}")
                    n += 1
        # time-varying sources, then constants
        self.src_lo = n
        varying: list[tuple[str, Driver]] = []
        for c in order:
            for d in comps[c].inputs:
                if d.source is not None and d.source.type != "constant":
                    slot[("src", f"{c}.{d.var.name}")] = n
                    varying.append((c, d))
                    names.append(f"source->{c}.{d.var.name}")
                    n += 1
        self.src_hi = n
        const_values: list[float] = []
        const_slot: dict[tuple[str, str], int] = {}
        for c in order:
            cw = comps[c]
            driven = {d.var.name for d in cw.inputs}
            starts = {v.name: val for v, val, _ in cw.start}
            for d in cw.inputs:
                if d.source is not None and d.source.type == "constant":
                    const_slot[(c, d.var.name)] = n
                    const_values.append(float(d.source.value))
                    n += 1
            for v in cw.info.vars.values():
                if v.causality == "input" and v.name not in driven and v.type != "String":
                    const_slot[(c, v.name)] = n
                    start = starts.get(v.name, v.start)
                    const_values.append(_number(start))
                    n += 1
        self.n = n
        self.out = np.zeros(max(n, 1))
        self.out[self.src_hi:self.src_hi + len(const_values)] = const_values
        self._const_slot = const_slot
        self.slot, self.names = slot, names
        # sources on the whole grid: row k holds every varying source at t_k
        t = time_grid(exp.start, exp.step, exp.n_steps)
        self.series = np.empty((exp.n_steps + 1, self.src_hi - self.src_lo))
        for j, (_, d) in enumerate(varying):
            self.series[:, j] = sample(d.source, t, exp.step)
        self.has_sources = self.src_hi > self.src_lo
        if self.has_sources:
            self.out[self.src_lo:self.src_hi] = self.series[0]
        # per-component ports
        n_in = sum(1 for c in order for d in comps[c].inputs
                   if d.var.type == "Real" and not (d.source is not None and d.source.type == "constant"))
        self.inp = np.zeros(max(n_in, 1))
        self.ports: list[Port] = []
        lo = 0
        for i, c in enumerate(order):
            p, lo = self._port(i, comps[c], lo)
            self.ports.append(p)
        self.out_c = (ctypes.c_double * len(self.out)).from_buffer(self.out)
        self.inp_c = (ctypes.c_double * len(self.inp)).from_buffer(self.inp)
        # record columns: an output's slot, or the slot of whatever drives an input
        self.record_slots = np.array([self.driver_slot(c, v) for c, v in wiring.record], dtype=np.intp)

    def driver_slot(self, comp: str, v: VarInfo) -> int:
        if v.causality == "output":
            return self.slot[(comp, v.name)]
        for d in self.wiring.comps[comp].inputs:
            if d.var.name == v.name:
                if d.src is not None:
                    return self.slot[d.src]
                if d.source.type != "constant":
                    return self.slot[("src", f"{comp}.{v.name}")]
        return self._const_slot[(comp, v.name)]

    def _port(self, i: int, cw: CompWiring, lo: int) -> tuple[Port, int]:
        p = Port(cw.name, i)
        # start values first: a constant source on the same input overrides its start
        p.constants = [(v.type, v.vr, to_fmu(v, val)) for v, val, _ in cw.start]
        reals = [v for v in cw.outputs if v.type == "Real"]
        p.out_maps = [(self.slot[(cw.name, v.name)], v.factor, v.offset) for v in reals if v.converts]
        if reals:
            p.out_lo = self.slot[(cw.name, reals[0].name)]
            p.out_n = len(reals)
            p.out_vr = (ctypes.c_uint * p.out_n)(*[v.vr for v in reals])
            p.out_view = (ctypes.c_double * p.out_n).from_buffer(self.out, p.out_lo * 8)
        for typ, attr in (("Integer", "int_out"), ("Boolean", "bool_out")):
            vs = [v for v in cw.outputs if v.type == typ]
            if vs:
                setattr(p, attr, ((ctypes.c_uint * len(vs))(*[v.vr for v in vs]), (ctypes.c_int * len(vs))(),
                                  [self.slot[(cw.name, v.name)] for v in vs]))
        real_in, int_in, bool_in = [], [], []
        for d in cw.inputs:
            is_const = d.source is not None and d.source.type == "constant"
            if is_const:
                p.constants.append((d.var.type, d.var.vr, to_fmu(d.var, d.source.value)))
                continue
            src_slot = self.slot[d.src] if d.src is not None else self.slot[("src", f"{cw.name}.{d.var.name}")]
            if d.src is not None:
                p.connected.append((d.var, src_slot, d.src[0]))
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
