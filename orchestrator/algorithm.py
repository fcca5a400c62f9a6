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

The algorithm only schedules: :class:`GaussSeidel` and :class:`Jacobi` are
two strategies behind one interface (``arrange``), which order the
components' stages of the per-step loop.  A stage's text comes from the bus
(connections.py: every value move, every key) and the slave (slave.py: every
FMI call, its ctypes functions); the algorithm binds neither.  For speed the
loop is generated as Python source once per run, everything bound as a local.
The master checks each returned status and, once per step, every Real output
it reads for NaN/inf.
"""
from __future__ import annotations

import ctypes
from dataclasses import dataclass, field

import numpy as np

from .connections import Bus
from .interface import Wiring, to_fmu
from .run_observers import Observer, Recorder
from .signals import grid_time
from .slave import Extracted, FmuCallError, Slave
from .slave_pool import FreshSlaves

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


def simulate(wiring: Wiring, bus: Bus, rec: Recorder, observers: list[Observer] | None = None,
             chunk: int = CHUNK, slaves_from=None) -> Outcome:
    """Run the wired scenario on its bus, recording into ``rec``; never raises
    for an FMU failure or Ctrl-C (status "failed" in the outcome,
    ``interrupted`` for Ctrl-C), always gives every FMU instance back to
    ``slaves_from`` (default :class:`FreshSlaves`: terminated and freed)."""
    pool = slaves_from if slaves_from is not None else FreshSlaves()
    exp = wiring.scenario.experiment
    observers = list(observers or [])
    outcome = Outcome()
    extracted = Extracted()
    slaves: dict[str, Slave] = {}
    started = False
    try:
        try:
            _acquire(pool, wiring, extracted, slaves)
            _initialise(wiring, bus, slaves)
            outcome.parameters = {name: s.reported_parameters() for name, s in slaves.items()}
            rec.take(bus.out, 0)
            info = {"n_steps": exp.n_steps, "t0": exp.start, "h": exp.step, "columns": rec.columns, "recorder": rec}
            for ob in observers:
                ob.started(info)
            started = True
            _step(_compile(bus, slaves, wiring, rec), exp, rec, chunk, outcome, observers)
        except _Fail as f:
            rec.n = f.r
            outcome.steps_done = f.k
            if f.i < 0:   # the finite check failed: the point with the non-finite output is kept too
                rec.extra_row(bus.out, f.k + 1)
            raise RunFailure(_explain(f, bus, slaves, wiring)) from None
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
    return outcome


def _acquire(pool, wiring: Wiring, extracted: Extracted, slaves: dict[str, Slave]) -> None:
    """An instance per component, in ``slaves`` as it comes (the caller gives back all it got)."""
    for name in wiring.order:
        cw = wiring.comps[name]
        try:
            slaves[name] = pool.acquire(name, cw.info, extracted.get(cw.info.path))
        except FmuCallError:
            raise
        except Exception as exc:  # noqa: BLE001 - fmpy raises plain Exception for an unloadable library
            raise RunFailure(f"FMU {name} ({cw.info.path.name}): cannot load: {exc}") from None


def _step(kernel, exp, rec: Recorder, chunk: int, outcome: Outcome, observers: list[Observer]) -> None:
    """Every step, in chunks with the observers told between them."""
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


def _initialise(wiring: Wiring, bus: Bus, slaves: dict[str, Slave]) -> None:
    exp = wiring.scenario.experiment
    # the last step ends at t_0 + n*h, which may exceed the written stop time in
    # its last bit: an FMU that enforces its stop time must not refuse it
    stop = max(exp.stop, grid_time(exp.start, exp.step, exp.n_steps))
    for port in bus.ports:
        s, cw = slaves[port.name], wiring.comps[port.name]
        s.set_grouped([(v.type, v.vr, to_fmu(v, val)) for v, val, _ in cw.parameters])
        s.setup(exp.start, stop)
        s.enter_init()
        s.set_grouped(port.constants)
    ready: set[str] = set()
    for port in bus.ports:
        s = slaves[port.name]
        # an input that closes a loop (driven from later in the order) keeps its start value at t0
        s.set_grouped(bus.initial_inputs(port, ready))
        s.exit_init()
        ready.add(port.name)
        bus.read_outputs(s, port)


class GaussSeidel:
    """Each component takes its inputs just before its own step."""

    @staticmethod
    def arrange(stages: list[tuple[list[str], list[str]]]) -> list[str]:
        return [line for gather, calls in stages for line in gather + calls]


class Jacobi:
    """Every component takes its inputs before any component steps."""

    @staticmethod
    def arrange(stages: list[tuple[list[str], list[str]]]) -> list[str]:
        return [line for gather, _ in stages for line in gather] + [line for _, calls in stages for line in calls]


ALGORITHMS = {"gauss-seidel": GaussSeidel, "jacobi": Jacobi}


def _compile(bus: Bus, slaves: dict[str, Slave], wiring: Wiring, rec: Recorder):
    """The per-step loop as a Python function with everything bound to locals:
    the bus's stages (per component: the moves into its inputs, then the
    slave's calls with the moves out of its outputs) in the order of the
    scenario's algorithm; then the sources, the finite check and the record."""
    exp = wiring.scenario.experiment
    # the step's time and size as C doubles shared by every doStep (a raw call converts no argument)
    env: dict = {"O": bus.out_c, "I": bus.inp_c, "t0": exp.start, "h": exp.step, "Fail": _Fail,
                 "Tc": ctypes.c_double(), "Hc": ctypes.c_double(exp.step), "ONE": ctypes.c_int(1)}
    lines = ["Tc.value = t0 + k * h", *ALGORITHMS[exp.ordering].arrange(bus.stages(slaves, env)), "k1 = k + 1"]
    lines += bus.source_lines(env) + bus.finite_check_lines(env) + rec.kernel_lines(bus.out, env)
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


def _explain(f: _Fail, bus: Bus, slaves: dict[str, Slave], wiring: Wiring) -> str:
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
