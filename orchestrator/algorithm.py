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
components' stages of the per-step loop.  What it runs is laid out before it
starts (a :class:`Plan`, master.py): each component's stage from the bus
(connections.py: every value move, every key), the lines after them from the
bus and the recorder, the first row, the failure's message; the FMI calls
come from the slave (slave.py: its ctypes functions).  The algorithm binds
no value and no FMI call, and turns back to none of them: it calls what it
was handed.  For speed the loop is generated as Python source once per run,
everything bound as a local.
The master checks each returned status and, once per step, every Real output
it reads for NaN/inf.
"""
from __future__ import annotations

import ctypes
import textwrap
from collections.abc import Callable
from contextlib import nullcontext
from dataclasses import dataclass, field

import numpy as np

from .connections import Stage
from .direct_calls import HeldInterrupts
from .fmu_log import STATUS
from .interface import Wiring
from .run_observers import Observer
from .signals import grid_time
from .slave import Extracted, FmuCallError, Slave
from .slave_pool import FreshSlaves

CHUNK = 1000  # steps between observer calls


class RunFailure(Exception):
    """A run stopped by an FMU: the message names the FMU, the variable or call, and the time."""


@dataclass
class Failure:
    """Where the per-step loop stopped, as the algorithm saw it."""

    index: int        # the stage whose call failed; -1: the finite check
    call: str
    k: int            # the step from t_k to t_{k+1}
    label: str = ""   # the returned status, as the FMI version names it
    detail: str = ""  # the FMU's last message


@dataclass
class Plan:
    """What the algorithm runs, laid out before it starts (master.py)."""

    stages: list[Stage]                 # per component in the order (connections.Bus.stages)
    tail: list[str]                     # after every stage: the sources, the finite check, the record
    env: dict                           # the names the stages' and the tail's lines use
    first_row: Callable[[], int]        # the record at t0; returns the rows taken
    explain: Callable[[Failure], str]   # a failure's one-line message
    info: dict = field(default_factory=dict)   # told to the observers at the start, beside the grid


@dataclass
class Outcome:
    status: str = "ok"
    error: str | None = None
    steps_done: int = 0
    rows: int = 0                       # rows recorded (the kernel's count)
    failure: Failure | None = None
    parameters: dict = field(default_factory=dict)
    fmu_log: dict = field(default_factory=dict)
    interrupted: bool = False


class _Fail(Exception):
    def __init__(self, i: int, call: str, k: int, r: int, status: int = 3):
        super().__init__(call)
        self.i, self.call, self.k, self.r, self.status = i, call, k, r, status


def simulate(wiring: Wiring, plan: Plan, observers: list[Observer] | None = None,
             chunk: int = CHUNK, slaves_from=None) -> Outcome:
    """Run the wired scenario as ``plan`` lays it out; never raises for an FMU
    failure or Ctrl-C (status "failed" in the outcome, ``interrupted`` for
    Ctrl-C), always gives every FMU instance back to ``slaves_from`` (default
    :class:`FreshSlaves`: terminated and freed)."""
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
            _initialise(exp, plan.stages, slaves)
            outcome.parameters = {name: s.reported_parameters() for name, s in slaves.items()}
            outcome.rows = plan.first_row()
            for ob in observers:
                ob.started({"n_steps": exp.n_steps, "t0": exp.start, "h": exp.step, **plan.info})
            started = True
            _step(_compile(plan, slaves, exp), exp, chunk, outcome, observers)
        except _Fail as f:
            outcome.rows, outcome.steps_done = f.r, f.k
            outcome.failure = _failure(f, plan.stages, slaves)
            raise RunFailure(plan.explain(outcome.failure)) from None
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


def _step(kernel, exp, chunk: int, outcome: Outcome, observers: list[Observer]) -> None:
    """Every step, in chunks with the observers told between them."""
    k = 0
    held = getattr(kernel, "held", None) or nullcontext()
    # inf * 0 in the finite check is expected to be NaN: no warning for it
    with np.errstate(invalid="ignore", over="ignore"):
        while k < exp.n_steps:
            k_end = min(k + chunk, exp.n_steps)
            with held:  # per chunk: the observers between chunks run with the host's own handler
                outcome.rows = kernel(k, k_end, outcome.rows)
            k = k_end
            outcome.steps_done = k
            t = grid_time(exp.start, exp.step, k)
            for ob in observers:
                ob.advanced(k - 1, t)


def _initialise(exp, stages: list[Stage], slaves: dict[str, Slave]) -> None:
    # the last step ends at t_0 + n*h, which may exceed the written stop time in
    # its last bit: an FMU that enforces its stop time must not refuse it
    stop = max(exp.stop, grid_time(exp.start, exp.step, exp.n_steps))
    for st in stages:
        s = slaves[st.port.name]
        s.set_grouped(st.parameters)
        s.setup(exp.start, stop)
        s.enter_init()
        s.set_grouped(st.constants)
    ready: set[str] = set()
    for st in stages:
        s = slaves[st.port.name]
        # an input that closes a loop (driven from later in the order) keeps its start value at t0
        s.set_grouped(st.inputs_at_t0(ready))
        s.exit_init()
        ready.add(st.port.name)
        st.outputs_at_t0(s)


class GaussSeidel:
    """Each component takes its inputs just before its own step."""

    # its moves and its input calls are adjacent: a slave may take the moves as its input calls
    moves_at_the_call = True

    @staticmethod
    def arrange(stages: list[tuple[list[str], list[str]]]) -> list[str]:
        return [line for gather, calls in stages for line in gather + calls]


class Jacobi:
    """Every component takes its inputs before any component steps."""

    moves_at_the_call = False  # the moves are a snapshot at t_k, taken before any call

    @staticmethod
    def arrange(stages: list[tuple[list[str], list[str]]]) -> list[str]:
        return [line for gather, _ in stages for line in gather] + [line for _, calls in stages for line in calls]


ALGORITHMS = {"gauss-seidel": GaussSeidel, "jacobi": Jacobi}


def _stage(st: Stage, slave: Slave, env: dict, moves_at_the_call: bool) -> tuple[list[str], list[str]]:
    """A stage's moves and calls: the slave's inputs and step, then each type's output
    call with the bus's moves out of it right after.  Where the moves come right before
    the calls, a slave on the direct path takes them as its input calls (the moves write
    into the block, the input buffer is skipped)."""
    into = st.gather_into if moves_at_the_call else None
    sets, step, gets = slave.kernel_lines(st.port, env, into)
    gather = [] if into is not None and getattr(slave, "direct", None) is not None else st.gather
    calls = sets + step
    for typ in ("Real", "Integer", "Boolean"):
        if typ in gets:
            calls += [gets[typ]] + st.scatter.get(typ, [])
    return gather, calls


def _compile(plan: Plan, slaves: dict[str, Slave], exp):
    """The per-step loop as a Python function with everything bound to locals:
    the stages (per component: the moves into its inputs, then the slave's
    calls with the moves out of its outputs) in the order of the scenario's
    algorithm; then the plan's tail (sources, finite check, record)."""
    # the step's time and size as C doubles shared by every doStep (a raw call converts no argument)
    env = dict(plan.env)
    env.update({"t0": exp.start, "h": exp.step, "Fail": _Fail,
                "Tc": ctypes.c_double(), "Hc": ctypes.c_double(exp.step), "ONE": ctypes.c_int(1)})
    strategy = ALGORITHMS[exp.ordering]
    stages = [_stage(st, slaves[st.port.name], env, strategy.moves_at_the_call) for st in plan.stages]
    direct = [s for s in slaves.values() if getattr(s, "direct", None) is not None]
    held = HeldInterrupts() if direct else None
    if not direct:
        clock = ["Tc.value = t0 + k * h"]
    else:
        # the direct path passes the step's time and size as the floats the C doubles hold
        # (direct_calls.py); tn is what the loader records as the last successful time
        exact = type(exp.start) is float and type(exp.step) is float
        clock = ["tk = t0 + k * h" if exact else "tk = fl(t0 + k * h)", "tn = tk + hs"]
        if len(direct) < len(slaves):
            clock.append("Tc.value = tk")
        env.update({"hs": float(exp.step), "fl": float, "pend": held.pend, "deliver": held.deliver})
    lines = [*clock, *strategy.arrange(stages), "k1 = k + 1", *plan.tail]
    if direct:
        lines.append("if pend: deliver()")  # a Ctrl-C held during the step (HeldInterrupts)
    names = sorted(env)
    src = (f"def kernel(k_begin, k_end, r, {', '.join(f'{n}={n}' for n in names)}):\n"
           "    nxt = r * dec\n"
           "    for k in range(k_begin, k_end):\n"
           + "".join(textwrap.indent(ln, " " * 8) + "\n" for ln in lines)
           + "    return r\n")
    ns = dict(env)
    exec(compile(src, "<orchestrator kernel>", "exec"), ns)  # noqa: S102 - our own generated source
    kernel = ns["kernel"]
    kernel.source = src
    kernel.held = held
    return kernel


def _failure(f: _Fail, stages: list[Stage], slaves: dict[str, Slave]) -> Failure:
    """What only the algorithm can tell of a failure, before the slaves are given back."""
    if f.i < 0:
        return Failure(-1, f.call, f.k)
    s = slaves[stages[f.i].port.name]
    s.state = "failed"
    label = s.api + (STATUS[f.status].capitalize() if 0 <= f.status < len(STATUS) else f"status {f.status}")
    return Failure(f.i, f.call, f.k, label, s.last_message())
