"""Helpers of the orchestrator tests: scenario text with the test FMUs' paths."""
from __future__ import annotations

import textwrap
from pathlib import Path


def write_scenario(tmp_path: Path, fmus: dict[str, Path], text: str, name: str = "scenario.toml") -> Path:
    """Write a scenario; ``@Gain@`` etc. become the test FMUs' paths."""
    text = textwrap.dedent(text)
    for model, path in fmus.items():
        text = text.replace(f"@{model}@", str(path))
    p = tmp_path / name
    p.write_text(text)
    return p


CHAIN = """
[experiment]
stop = {stop}
step = {step}
ordering = "{ordering}"

[components.integ]
fmu = "@Integrator@"
parameters = {{ y0 = 1.0 }}

[components.g1]
fmu = "@Gain@"
parameters = {{ k = 2.0 }}

[components.g2]
fmu = "@Gain@"
parameters = {{ k = 3.0 }}

[sources]
"integ.u" = 1.0

[[connections]]
from = "integ.y"
to = "g1.u"

[[connections]]
from = "g1.y"
to = "g2.u"

[record]
variables = ["integ.y", "g1.y", "g2.y"]
"""


def chain(ordering="gauss-seidel", stop=0.01, step=0.001) -> str:
    return CHAIN.format(ordering=ordering, stop=stop, step=step)


# an Integrator into a FaultInjector (failing at 5 ms as ``mode`` says) into a Gain
FAULT = """
[experiment]
stop = 0.01
step = 0.001
ordering = "{ordering}"

[components.integ]
fmu = "@Integrator@"

[components.f]
fmu = "@FaultInjector@"
parameters = {{ t_fail = 0.005, mode = {mode} }}

[components.g]
fmu = "@Gain@"

[sources]
"integ.u" = 1.0

[[connections]]
from = "integ.y"
to = "f.u"

[[connections]]
from = "f.y"
to = "g.u"
"""


def paper_soft_copy(folder: Path, stop: float, name: str = "") -> Path:
    """scenarios/paper_soft.toml stopped at ``stop``, its FMU paths absolute, written into ``folder``
    as ``name``.toml (default paper_soft_<stop>s.toml)."""
    from conftest import ROOT

    text = (ROOT / "scenarios" / "paper_soft.toml").read_text()
    assert "stop = 14.0" in text and '"../fmus/' in text
    text = text.replace("stop = 14.0", f"stop = {stop!r}").replace('"../fmus/', f'"{ROOT / "fmus"}/')
    path = folder / f"{name or f'paper_soft_{stop:g}s'}.toml"
    path.write_text(text)
    return path
