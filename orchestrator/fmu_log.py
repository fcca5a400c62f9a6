"""The FMUs' messages as the master keeps them: each instance's recent lines in the
``log`` of the Slave that runs it, labelled by status.  One place for the three ways a
message arrives: the FMI 2.0 logger callback (slave.py), FMI 3.0's (slave3.py) and the
direct path, which hands on the block's queued messages as the loader would
(direct_calls.py)."""
from __future__ import annotations

STATUS = ("ok", "warning", "discard", "error", "fatal", "pending")

# instance name -> the Slave whose log receives its messages (the FMI 2.0 callback
# knows an instance only by the name it was instantiated with)
LIVE: dict = {}


def line(status: int, text: str) -> str:
    """A message as Slave.log keeps it: ``[warning] text``."""
    label = STATUS[status] if 0 <= status < len(STATUS) else str(status)
    return f"[{label}] {text}"


def to_instance(name: str, status: int, text: str) -> None:
    """The message to the log of the live instance ``name``, if there is one."""
    target = LIVE.get(name)
    if target is not None:
        target.log.append(line(status, text))
