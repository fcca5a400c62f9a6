"""Applying :class:`~orchestrator.scenario.Overrides` to a Scenario: the
command line's ``--fmu``, ``--native``, ``--map``, ``--param``, ``--start``,
``--scale`` and ``--seed``, the API's keywords, a sweep run's values.  Values given as
text are read as a scenario file's are (scenario_values.py); every refusal
names the flag, the reference and the value."""
from __future__ import annotations

import math
from pathlib import Path

from .native import with_native
from .scenario import Overrides, Scenario, ScenarioError, suggest
from .scenario_values import Reader, load_map, parse_cli_value, read_map, read_values


def scale_source(sc: Scenario, ref: str, factor, key: str) -> None:
    """Multiply the values of the source that drives ``ref`` (``comp.var``) by ``factor``."""
    r = Reader(sc.path)
    comp, var = r.ref(ref, key)
    try:
        f = float(parse_cli_value(factor) if isinstance(factor, str) else factor)
    except (TypeError, ValueError):
        raise ScenarioError(key, ref, factor, "a scale factor must be a number") from None
    if not math.isfinite(f) or isinstance(factor, bool):
        raise ScenarioError(key, ref, factor, "a scale factor must be a finite number")
    for src in sc.sources:
        if src.target == (comp, var):
            src.value, src.before, src.after = src.value * f, src.before * f, src.after * f
            src.values = [v * f for v in src.values]
            return
    driven = [f"{c}.{v}" for c, v in (s.target for s in sc.sources)]
    raise ScenarioError(key, ref, factor, f"no source drives {ref} in {sc.path}{suggest(ref, driven)}"
                        + (f" (sources drive: {', '.join(driven)})" if driven else " (it has no sources)"))


def _seed(given) -> int:
    try:
        seed = parse_cli_value(given) if isinstance(given, str) else given
        if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**31:
            raise TypeError
    except TypeError:
        raise ScenarioError("--seed", "seed", given, "must be an integer in 0 .. 2**31-1") from None
    return seed


def apply_overrides(sc: Scenario, overrides: Overrides) -> None:
    """Apply ``overrides`` (or the API's mapping of the same names) to ``sc``, in place;
    ``sc.overrides`` holds them resolved (``native`` as the ``fmu`` entries it stands for)."""
    ov = Overrides.of(overrides, sc.path)
    if not isinstance(ov.native, bool):
        raise ScenarioError(sc.path, "overrides.native", ov.native, "must be true or false")
    if ov.native:   # the twins of the scenario's own FMUs, before any --fmu replaces one
        ov = with_native(ov, sc)
    r = Reader(sc.path)
    if ov.seed is not None:
        sc.experiment.seed = _seed(ov.seed)
    names = list(sc.components)

    def known(flag: str, comp: str, value) -> None:
        if comp not in sc.components:
            raise ScenarioError(flag, comp, value, f"unknown component{suggest(comp, names)} (components: {', '.join(names)})")

    for comp, p in ov.fmu.items():
        known("--fmu", comp, str(p))
        sc.components[comp].fmu = Path(p).resolve()
        sc.components[comp].key = f"--fmu {comp}"
    for comp, spec in ov.map.items():
        known("--map", comp, str(spec))
        sc.components[comp].map = load_map(spec, comp) if isinstance(spec, (str, Path)) else \
            read_map(Reader(Path("--map")), spec, f"--map {comp}")
    for kind, attr in (("param", "parameters"), ("start", "start")):
        for ref, raw in getattr(ov, kind).items():
            comp, var = r.ref(ref, f"--{kind}")
            if comp not in sc.components:
                raise ScenarioError(f"--{kind}", ref, raw, f"unknown component{suggest(comp, names)} "
                                                           f"(components: {', '.join(names)})")
            v = read_values(r, {var: parse_cli_value(raw) if isinstance(raw, str) else raw}, f"--{kind} {comp}")[var]
            v.key = f"--{kind} {ref}"
            getattr(sc.components[comp], attr)[var] = v
    for ref, factor in ov.scale.items():
        scale_source(sc, ref, factor, f"--scale {ref}")
    sc.overrides = ov

