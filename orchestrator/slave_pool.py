"""Where a run gets its slaves: a fresh instance per component and run
(:class:`FreshSlaves`), or instances kept loaded between the runs of a
sweep worker (:class:`ReusedSlaves`); FMI 2.0 or 3.0 (slave.py, slave3.py)
behind the one :class:`~orchestrator.slave.Slave` interface."""
from __future__ import annotations

from .interface import FmuInfo
from .slave import Slave


def slave_class(info: FmuInfo) -> type[Slave]:
    """The instance class of an FMU's FMI version: the master sees one interface."""
    if info.fmi_version.startswith("3."):
        from .slave3 import Slave3  # fmpy's FMI 3.0 module only for an FMI 3.0 FMU (start-up time)

        return Slave3
    return Slave


class FreshSlaves:
    """One new instance per component and run, freed after it (``run_scenario``'s default)."""

    def acquire(self, name: str, info: FmuInfo, unzip_dir: str) -> Slave:
        s = slave_class(info)(name, info, unzip_dir)
        try:
            s.instantiate()
        except BaseException:
            s.close()
            raise
        return s

    def release(self, s: Slave) -> None:
        s.close()


class ReusedSlaves(FreshSlaves):
    """Instances kept loaded between the runs of one process (a sweep worker).

    A run takes the idle instance of its component and FMU (same name, file and
    GUID), and gives it back recycled (see :meth:`Slave.recycle`); one that an
    FMU will not recycle is freed and replaced by a fresh one next time.  One
    run at a time per pool: a pool is not shared between threads."""

    def __init__(self, how: str = "reset"):
        if how not in ("reset", "reinstantiate"):
            raise ValueError(f"ReusedSlaves(how={how!r}): expected 'reset' or 'reinstantiate'")
        self.how = how
        self._idle: dict[tuple, Slave] = {}
        self.created = self.reused = 0

    @staticmethod
    def _key(name: str, info: FmuInfo, unzip_dir: str) -> tuple:
        return name, str(info.path), info.guid, unzip_dir

    def acquire(self, name: str, info: FmuInfo, unzip_dir: str) -> Slave:
        s = self._idle.pop(self._key(name, info, unzip_dir), None)
        if s is None:
            self.created += 1
            return super().acquire(name, info, unzip_dir)
        self.reused += 1
        s.reclaim(info)
        return s

    def release(self, s: Slave) -> None:
        key = self._key(s.name, s.info, s.fmu.unzipDirectory)
        if key in self._idle or not s.recycle(self.how):
            s.close()
        else:
            self._idle[key] = s

    def close(self) -> None:
        for s in self._idle.values():
            s.close()
        self._idle.clear()
