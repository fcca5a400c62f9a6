"""The cross-check of our master with fmpy's own SSP master, on an exported
.ssp (tests/test_ssp.py, benchmarks/ssp_vs_fmpy.py): not part of the master."""
from __future__ import annotations

from pathlib import Path

from orchestrator.ssp import read_ssp, source_connector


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

    from orchestrator.signals import sample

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
    from orchestrator.slave import Extracted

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
