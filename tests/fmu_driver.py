"""Drive one FMU by variable name through fmpy (for tests of a block alone)."""
from __future__ import annotations

import shutil

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave, defaultCallbacks, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE


class FmuDriver:
    def __init__(self, path, instance: str = "inst", t0: float = 0.0):
        self.path = str(path)
        self.md = read_model_description(self.path)
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.dir = extract(self.path)
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.dir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=instance)
        self.log: list[tuple[int, str]] = []  # (status, message) of every log call
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(self._logger)
        cb.allocateMemory = defaultCallbacks.allocateMemory
        cb.freeMemory = defaultCallbacks.freeMemory
        cb.stepFinished = defaultCallbacks.stepFinished
        cb.componentEnvironment = None
        self._callbacks = cb  # ctypes must keep it alive as long as the instance
        self.fmu.instantiate(callbacks=cb, loggingOn=True)
        self.fmu.setupExperiment(startTime=t0)
        self.fmu.enterInitializationMode()
        self.t = t0
        self.closed = False

    def _logger(self, env, instance, status, category, message):
        self.log.append((int(status), message.decode("utf-8", "replace")))

    def log_text(self) -> str:
        return "\n".join(m for _, m in self.log)

    def set(self, **values) -> None:
        for name, value in values.items():
            v = self.vars[name]
            if v.type == "Real":
                self.fmu.setReal([v.valueReference], [float(value)])
            elif v.type == "Integer":
                self.fmu.setInteger([v.valueReference], [int(value)])
            elif v.type == "Boolean":
                self.fmu.setBoolean([v.valueReference], [bool(value)])
            else:
                raise TypeError(f"{name}: type {v.type}")

    def get(self, *names):
        out = []
        for name in names:
            v = self.vars[name]
            if v.type == "Real":
                out.append(self.fmu.getReal([v.valueReference])[0])
            elif v.type == "Integer":
                out.append(self.fmu.getInteger([v.valueReference])[0])
            else:
                out.append(self.fmu.getBoolean([v.valueReference])[0])
        return out[0] if len(out) == 1 else out

    def initialize(self) -> None:
        self.fmu.exitInitializationMode()

    def step(self, h: float, **inputs) -> None:
        if inputs:
            self.set(**inputs)
        self.fmu.doStep(currentCommunicationPoint=self.t, communicationStepSize=h)
        self.t += h  # tests only; the orchestrator uses t0 + k*h

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        try:
            self.fmu.terminate()
        except Exception:  # noqa: BLE001 - an FMU in error state may refuse terminate
            pass
        self.fmu.freeInstance()
        shutil.rmtree(self.dir, ignore_errors=True)


def init_refused_log(path, **params) -> str:
    """Set ``params`` on a fresh instance and require fmi2ExitInitializationMode
    to return fmi2Error (not fatal: the instance stays valid and is freed);
    returns what the FMU logged."""
    import pytest
    from fmpy.fmi1 import FMICallException

    d = FmuDriver(path, "bad")
    try:
        d.set(**params)
        with pytest.raises(FMICallException) as info:
            d.initialize()
        assert info.value.status == 3
        return d.log_text()
    finally:
        d.close()
