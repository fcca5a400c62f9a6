"""What a sweep runs: factors, their values, and one run per point and sample.

One grammar for the command line and the ``[sweep]`` table of a TOML file::

    --grid ttarc.Gamma=0,0.3,0.5,0.7        "ttarc.Gamma" = [0, 0.3, 0.5, 0.7]
    --grid ttarc.Gamma=linspace:0,0.7,8      "ttarc.Gamma" = "linspace:0,0.7,8"
    --vary plant.m_p=uniform:0,0.05          "plant.m_p" = "uniform:0,0.05"
    --vary plant.EI*=uniform:0.8,1.2         "plant.EI*" = "uniform:0.8,1.2"

``NAME=`` sets the value (SI, or a quantity with a unit such as ``"5 N/m"``);
``NAME*=`` multiplies the base scenario's value (its parameter, or else the
FMU's start value) by a factor.  An input driven by a source (``plant.env_K_e``)
can only be varied as a factor: the source's values are scaled (``--scale``).

Runs: the grid is the product of the grid factors in the order written (the
last one fastest); with ``samples = S`` every grid point is run with the same S
Monte Carlo samples, so grid points are compared on the same draws (paired).
Run ``i`` is grid point ``i // S``, sample ``i % S``.  Seeds are derived with
numpy's ``SeedSequence`` (a documented, version-stable algorithm):

- the run's ``experiment.seed``: ``SeedSequence(seed, spawn_key=(0, i))``;
- sample ``j``'s draws: ``default_rng(SeedSequence(seed, spawn_key=(1, j)))``,
  one draw per vary factor in the order written.

So a run depends only on the sweep seed and its index: growing ``samples``
keeps the runs already there, and ``slfm run`` with the recorded parameters
and seed reproduces any one of them.
"""
from __future__ import annotations

import hashlib
import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..limits import hint, limit
from ..scenario import Overrides, Scenario, ScenarioError, suggest
from ..scenario_file import load_scenario
from ..scenario_values import decode_toml, parse_cli_value

DISTRIBUTIONS = {"uniform": ("low", "high"), "loguniform": ("low", "high"), "normal": ("mean", "std")}
SWEEP_KEYS = ("scenario", "seed", "samples", "grid", "vary", "metrics", "plot")
PLOT_KEYS = {"heatmap": ("kind", "x", "y", "values", "title"), "distribution": ("kind", "by", "values", "title")}
METRICS = ("auto", "paper", "signals")


@dataclass
class Factor:
    """One swept quantity: ``ref`` is ``comp.var``; ``factor`` True for ``NAME*``."""

    ref: str
    factor: bool
    key: str                                  # where it was written, for errors
    values: list = field(default_factory=list)  # grid
    dist: str | None = None                    # vary
    args: tuple = ()
    target: str = "param"                      # "param" or "source", resolved against the scenario
    base: float | None = None                  # the value a factor multiplies (parameters)
    where: object = None                       # the file or flag it was written in
    raw: object = None                         # the spec as written

    @property
    def column(self) -> str:
        return self.ref + ("*" if self.factor else "")

    def draw(self, rng: np.random.Generator) -> float:
        a, b = self.args
        if self.dist == "uniform":
            return float(rng.uniform(a, b))
        if self.dist == "loguniform":
            return float(math.exp(rng.uniform(math.log(a), math.log(b))))
        return float(rng.normal(a, b))

    def spec(self) -> dict:
        return {"ref": self.ref, "factor": self.factor, "values": [_jsonable(v) for v in self.values],
                "dist": self.dist, "args": list(self.args)}


@dataclass
class Run:
    index: int                  # grid point index // samples, sample index % samples
    seed: int
    values: dict                # column -> value as the table records it
    overrides: Overrides        # for run_scenario: param, scale, seed


@dataclass
class Design:
    scenario: Path
    seed: int
    samples: int
    grid: list[Factor]
    vary: list[Factor]
    metrics: str = "auto"
    base_overrides: Overrides = field(default_factory=Overrides)
    source: str = ""            # where the design was read from (a file, or the command line)
    plots: list = field(default_factory=list)   # [[sweep.plot]] tables, checked (see report.py)

    @property
    def factors(self) -> list[Factor]:
        return self.grid + self.vary

    @property
    def n_points(self) -> int:
        return math.prod(len(f.values) for f in self.grid) if self.grid else 1

    @property
    def n_runs(self) -> int:
        return self.n_points * max(self.samples, 1)

    def value_columns(self) -> list[str]:
        cols = []
        for f in self.factors:
            cols.append(f.column)
            if f.factor and f.target == "param":
                cols.append(f.ref)     # the value the run set
        return cols

    def runs(self) -> list[Run]:
        return list(self.iter_runs())

    def iter_runs(self):
        """The runs in index order, made one at a time (a dry run lists the first N of a large sweep)."""
        points = itertools.product(*[f.values for f in self.grid]) if self.grid else [()]
        n_s = max(self.samples, 1)
        draws: dict[int, tuple] = {}
        for p, point in enumerate(points):
            for j in range(n_s):
                if j not in draws:
                    draws[j] = self._draws(j) if self.samples else ()
                yield self._run(p * n_s + j, point, draws[j])

    def run(self, i: int) -> Run:
        """Run ``i`` alone, without making the others."""
        n_s = max(self.samples, 1)
        p, j = divmod(i, n_s)
        point = []
        for f in reversed(self.grid):        # the last grid factor varies fastest
            p, k = divmod(p, len(f.values))
            point.append(f.values[k])
        return self._run(i, tuple(reversed(point)), self._draws(j) if self.samples else ())

    def _run(self, i: int, point: tuple, draws: tuple) -> Run:
        assigned = list(zip(self.grid, point)) + list(zip(self.vary, draws))
        values, param, scale = {}, {}, {}
        for f, v in assigned:
            values[f.column] = v
            if f.target == "source":
                scale[f.ref] = float(v)
            elif f.factor:
                param[f.ref] = values[f.ref] = float(v) * f.base
            else:
                param[f.ref] = v
        seed = run_seed(self.seed, i)
        return Run(i, seed, values, Overrides(param=param, scale=scale, seed=seed))

    def _draws(self, j: int) -> tuple:
        rng = np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=(1, j)))
        return tuple(f.draw(rng) for f in self.vary)

    def fingerprint(self, sc: Scenario) -> dict:
        """What makes two sweeps the same sweep (a resume must match it): the scenario's
        file and experiment (which an API caller may have changed in memory), the
        overrides for every run, the seed, the samples, the factors, the metric set."""
        return {"scenario_sha256": hashlib.sha256(sc.text.encode()).hexdigest(),
                "experiment": repr(sc.experiment),
                "base_overrides": dict(sorted(self.base_overrides.given().items())),
                "seed": self.seed, "samples": self.samples,
                "grid": [f.spec() for f in self.grid], "vary": [f.spec() for f in self.vary],
                "metrics": self.metrics}


def run_seed(sweep_seed: int, index: int) -> int:
    """The ``experiment.seed`` of run ``index``: 31 bits, an FMI Integer."""
    word = np.random.SeedSequence(sweep_seed, spawn_key=(0, index)).generate_state(1, np.uint32)[0]
    return int(word) & 0x7FFFFFFF


def _jsonable(v):
    return v if isinstance(v, (int, float, str, bool)) else str(v)


# ---------------------------------------------------------------------------
# parsing
# ---------------------------------------------------------------------------

def _err(where, key, value, problem) -> ScenarioError:
    return ScenarioError(where, key, value, problem)


def _name(text: str, where, key) -> tuple[str, bool]:
    name = text.strip()
    factor = name.endswith("*")
    name = name.rstrip("*").strip()
    comp, dot, var = name.partition(".")
    if not dot or not comp or not var:
        raise _err(where, key, text, "must be 'component.variable' (or 'component.variable*' for a factor)")
    return name, factor


def _numbers(items: list, where, key, what: str) -> list[float]:
    out = []
    for x in items:
        v = parse_cli_value(x.strip()) if isinstance(x, str) else x
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise _err(where, key, x, f"{what} must be finite numbers")
        out.append(float(v))
    return out


def parse_grid(name: str, raw, where, key) -> Factor:
    """A grid factor from a TOML array or the command line's ``V1,V2`` / ``linspace:A,B,N``."""
    ref, factor = _name(name, where, key)
    if isinstance(raw, str) and raw.strip().startswith("linspace:"):
        parts = raw.strip()[len("linspace:"):].split(",")
        if len(parts) != 3:
            raise _err(where, key, raw, "linspace takes three values: linspace:START,STOP,N")
        a, b, n = _numbers(parts, where, key, "linspace's START, STOP and N")
        if n < 1 or n != int(n):
            raise _err(where, key, raw, "linspace's N must be a whole number >= 1")
        if n > limit("runs"):
            raise _err(where, key, raw, f"linspace's N is more runs than a sweep may have; {hint('runs')}")
        values = [float(x) for x in np.linspace(a, b, int(n))]
    elif isinstance(raw, str):
        values = [parse_cli_value(x.strip()) for x in raw.split(",") if x.strip()]
    elif isinstance(raw, list):
        values = list(raw)
    else:
        raise _err(where, key, raw, "a grid is a list of values, 'V1,V2,...' or 'linspace:START,STOP,N'")
    if not values:
        raise _err(where, key, raw, "a grid needs at least one value")
    if factor:
        values = _numbers(values, where, key, "factors")
    for v in values:
        if isinstance(v, float) and not math.isfinite(v):
            raise _err(where, key, v, "grid values must be finite")
        if isinstance(v, (list, dict)):
            raise _err(where, key, v, "a grid value is a number, a boolean or a string such as '5 N/m'")
    return Factor(ref, factor, key, values=values, where=where, raw=raw)


def parse_vary(name: str, raw, where, key) -> Factor:
    """A Monte Carlo factor ``DIST:A,B`` (uniform, loguniform: bounds; normal: mean, std)."""
    ref, factor = _name(name, where, key)
    if not isinstance(raw, str) or ":" not in raw:
        raise _err(where, key, raw, f"expected DIST:A,B with DIST one of {', '.join(DISTRIBUTIONS)}")
    dist, _, rest = raw.strip().partition(":")
    dist = dist.strip()
    if dist not in DISTRIBUTIONS:
        raise _err(where, key, raw, f"unknown distribution {dist!r}{suggest(dist, DISTRIBUTIONS)} "
                                    f"(known: {', '.join(DISTRIBUTIONS)})")
    args = _numbers(rest.split(","), where, key, f"{dist}'s {' and '.join(DISTRIBUTIONS[dist])}")
    if len(args) != 2:
        raise _err(where, key, raw, f"{dist} takes two values: {dist}:{','.join(DISTRIBUTIONS[dist]).upper()}")
    a, b = args
    if dist in ("uniform", "loguniform") and not a < b:
        raise _err(where, key, raw, f"{dist} needs low < high")
    if dist == "loguniform" and a <= 0:
        raise _err(where, key, raw, "loguniform needs low > 0")
    if dist == "normal" and b < 0:
        raise _err(where, key, raw, "normal needs std >= 0")
    return Factor(ref, factor, key, dist=dist, args=(a, b), where=where, raw=raw)


def _cli_items(items, flag: str, parse) -> list[Factor]:
    out = []
    for item in items or []:
        name, sep, value = item.partition("=")
        if not sep:
            raise _err(flag, None, item, "expected component.variable=SPEC (or component.variable*=SPEC)")
        out.append(parse(name, value, flag, name.strip()))
    return out


def _int(where, key, raw, lo: int) -> int:
    if isinstance(raw, bool) or not isinstance(raw, int) or raw < lo:
        raise _err(where, key, raw, f"must be an integer >= {lo}")
    return raw


def load_design(path, *, grid=None, vary=None, samples: int | None = None, seed: int | None = None,
                metrics: str | None = None, base_overrides: Overrides | None = None) -> tuple[Design, Scenario]:
    """A design from a sweep file (or a scenario with a ``[sweep]`` table, or a plain
    scenario), with the command line's ``--grid``/``--vary`` (added, or replacing a
    factor of the same name), ``--samples``, ``--seed``; resolved against the scenario."""
    from ..files import read_text

    path = Path(path)
    doc = decode_toml(read_text(path, "sweep file"), path)
    sw = doc.get("sweep", {})
    if not isinstance(sw, dict):
        raise _err(path, "sweep", sw, "must be a table")
    for k in sw:
        if k not in SWEEP_KEYS:
            raise _err(path, f"sweep.{k}", sw[k], f"unknown key{suggest(k, SWEEP_KEYS)} (allowed: {', '.join(SWEEP_KEYS)})")
    if "scenario" in sw:
        if not isinstance(sw["scenario"], str):
            raise _err(path, "sweep.scenario", sw["scenario"], "must be a path (relative to the sweep file)")
        scenario = (path.resolve().parent / sw["scenario"]).resolve()
        if not scenario.exists():
            raise _err(path, "sweep.scenario", sw["scenario"], f"scenario file not found: {scenario}")
    elif "experiment" in doc:
        scenario = path.resolve()
    else:
        raise _err(path, "sweep.scenario", None, "a sweep file names its base scenario (scenario = \"...\")")
    factors_grid = [parse_grid(k, v, path, f'sweep.grid."{k}"') for k, v in _table(sw, "grid", path).items()]
    factors_vary = [parse_vary(k, v, path, f'sweep.vary."{k}"') for k, v in _table(sw, "vary", path).items()]
    for new, into in ((_cli_items(grid, "--grid", parse_grid), factors_grid),
                      (_cli_items(vary, "--vary", parse_vary), factors_vary)):
        for f in new:
            into[:] = [g for g in into if g.ref != f.ref] + [f]
    d = Design(scenario=scenario,
               seed=_int(path, "sweep.seed", sw.get("seed", 0), 0) if seed is None else _int("--seed", "seed", seed, 0),
               samples=(_int(path, "sweep.samples", sw.get("samples", 0), 0) if samples is None
                        else _int("--samples", "samples", samples, 0)),
               grid=factors_grid, vary=factors_vary,
               metrics=metrics or sw.get("metrics", "auto"), base_overrides=Overrides.of(base_overrides),
               source=str(path))
    d.plots = _plots(sw.get("plot", []), path, d)
    if d.metrics not in METRICS:
        raise _err(path if metrics is None else "--metrics", "sweep.metrics", d.metrics,
                   f"must be one of {', '.join(METRICS)}")
    if d.vary and not d.samples:
        raise _err(path, "sweep.samples", d.samples, "vary factors need samples >= 1 (--samples N)")
    if not d.factors:
        raise _err(path, "sweep", None, "nothing to sweep: give grid or vary factors (--grid, --vary)")
    if d.n_runs > limit("runs"):
        sizes = " x ".join(str(len(f.values)) for f in d.grid) or "1"
        raise _err(path, "sweep", f"{sizes} grid points x {max(d.samples, 1)} samples",
                   f"{d.n_runs} runs: too many; {hint('runs')}")
    refs = [f.ref for f in d.factors]
    twice = sorted({r for r in refs if refs.count(r) > 1})
    if twice:
        raise _err(path, "sweep", twice, "a variable is both a grid and a vary factor")
    sc = load_scenario(scenario, d.base_overrides or None)
    d.base_overrides = sc.overrides   # resolved: --native as the --fmu entries it stands for
    resolve(d, sc)
    return d, sc


def _plots(raw, path, d: Design) -> list[dict]:
    if isinstance(raw, dict):
        raw = [raw]
    if not isinstance(raw, list):
        raise _err(path, "sweep.plot", raw, "must be [[sweep.plot]] tables")
    out = []
    for i, p in enumerate(raw):
        key = f"sweep.plot[{i}]"
        if not isinstance(p, dict) or p.get("kind") not in PLOT_KEYS:
            raise _err(path, f"{key}.kind", p.get("kind") if isinstance(p, dict) else p,
                       f"must be one of {', '.join(PLOT_KEYS)}")
        for k in p:
            if k not in PLOT_KEYS[p["kind"]]:
                raise _err(path, f"{key}.{k}", p[k], f"unknown key (allowed: {', '.join(PLOT_KEYS[p['kind']])})")
        vals = p.get("values")
        if not isinstance(vals, list) or not vals or not all(isinstance(v, str) for v in vals):
            raise _err(path, f"{key}.values", vals, "must be a non-empty list of metric column names")
        grid_cols = [f.column for f in d.grid]
        for axis in (("x", "y") if p["kind"] == "heatmap" else ("by",)):
            if axis not in p and axis == "by":
                continue
            if p.get(axis) not in grid_cols:
                raise _err(path, f"{key}.{axis}", p.get(axis), f"must be a grid factor ({', '.join(grid_cols) or 'none'})")
        out.append(p)
    return out


def _table(sw: dict, key: str, path) -> dict:
    t = sw.get(key, {})
    if not isinstance(t, dict):
        raise _err(path, f"sweep.{key}", t, "must be a table of \"component.variable\" = spec")
    return t


def resolve(d: Design, sc: Scenario) -> None:
    """Each factor against the base scenario and its FMUs: a parameter (its base value
    for a factor) or a source-driven input (factors only)."""
    from ..interface import wire

    w = wire(sc)
    driven = {f"{c}.{v}" for c, v in (s.target for s in sc.sources)}
    for f in d.factors:
        comp, var = f.ref.split(".", 1)
        if comp not in w.comps:
            raise _err(f.where, f.key, f.raw, f"unknown component {comp!r}{suggest(comp, w.comps)} "
                                               f"(components: {', '.join(w.comps)})")
        info = w.comps[comp].info
        v = info.vars.get(var)
        if f.ref in driven:
            if not f.factor:
                raise _err(f.where, f.key, f.raw, f"{f.ref} is driven by a source in {sc.path}: vary it as a "
                                                   f"factor ({f.ref}*=...), which scales the source's values")
            f.target = "source"
            continue
        if v is None or v.causality != "parameter":
            pool = [n for n, x in info.vars.items() if x.causality == "parameter"]
            what = "has no variable" if v is None else f"has {var!r} as an {v.causality}, not a parameter:"
            raise _err(f.where, f.key, f.raw, f"{info.path.name} {what} {var!r}{suggest(var, pool)}"
                                               + ("" if v is None else " (only parameters and source-driven inputs)"))
        if f.factor:
            if v.type != "Real":
                raise _err(f.where, f.key, f.raw, f"{f.ref} is {v.type}: a factor applies to a Real parameter")
            set_ = {pv.name: val for pv, val, _ in w.comps[comp].parameters}
            try:
                f.base = float(set_[var] if var in set_ else v.start)
            except (TypeError, ValueError):
                raise _err(f.where, f.key, f.raw, f"{f.ref} has no numeric base value to multiply") from None


def _shown(values: list) -> str:
    """A grid's values; a long one (a linspace of thousands) by its ends and length."""
    if len(values) <= 12:
        return str(values)
    return f"[{', '.join(map(repr, values[:3]))}, ..., {', '.join(map(repr, values[-2:]))}] ({len(values)} values)"


def describe(d: Design) -> str:
    parts = [f"{f.column} in {_shown(f.values)}" for f in d.grid]
    parts += [f"{f.column} ~ {f.dist}{tuple(f.args)}" for f in d.vary]
    return (f"{d.n_runs} runs of {d.scenario.name}: " + "; ".join(parts)
            + (f"; {d.samples} samples per point" if d.samples else "") + f"; sweep seed {d.seed}")


