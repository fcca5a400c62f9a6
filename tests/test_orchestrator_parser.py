"""Property tests of the scenario parser (no FMU involved)."""
from __future__ import annotations

import json

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from orchestrator.scenario import ScenarioError
from orchestrator.scenario_file import grid_steps, parse_scenario
from orchestrator.scenario_values import parse_cli_value
from orchestrator.toml_text import toml_value
from orchestrator.units import SCENARIO_UNITS, parse_quantity


def toml(doc: dict) -> str:
    return "".join(f"{json.dumps(k)} = {toml_value(v)}\n" for k, v in doc.items())


@settings(max_examples=300, deadline=None)
@given(start=st.floats(-1e3, 1e3, allow_nan=False), step=st.floats(1e-6, 1.0), n=st.integers(1, 10**6))
def test_a_whole_number_of_steps_is_accepted(start, step, n):
    stop = start + n * step
    assert grid_steps(start, stop, step) == n


@settings(max_examples=200, deadline=None)
@given(step=st.floats(1e-4, 1.0), n=st.integers(1, 10**5), frac=st.floats(0.01, 0.99))
def test_a_fraction_of_a_step_is_refused(step, n, frac):
    assert grid_steps(0.0, (n + frac) * step, step) == -1


@given(v=st.floats(-1e6, 1e6, allow_nan=False), unit=st.sampled_from(sorted(SCENARIO_UNITS)))
def test_quantities_convert_to_si(v, unit):
    si_value, si_unit = parse_quantity(f"{v!r} {unit}")
    assert si_unit == SCENARIO_UNITS[unit][0]
    assert si_value == v * SCENARIO_UNITS[unit][1]


@given(v=st.one_of(st.integers(-10**9, 10**9), st.floats(allow_nan=False, allow_infinity=False), st.booleans()))
def test_cli_values_are_toml_values(v):
    assert parse_cli_value(toml_value(v)) == v


# Documents built from the schema's own vocabulary with random values: the
# parser either accepts them or raises ScenarioError, never anything else.
KEYS = ["experiment", "components", "connections", "sources", "record", "start", "stop", "step", "ordering",
        "order", "seed", "fmu", "parameters", "from", "to", "type", "time", "before", "after", "times", "values",
        "value", "unit", "file", "interpolation", "variables", "decimation", "a", "a.b", "plant.u", "x"]
scalars = st.one_of(st.integers(-5, 5), st.floats(allow_nan=True), st.booleans(),
                    st.sampled_from(["gauss-seidel", "jacobi", "a.b", "plant.u", "1 ms", "-25 deg", "x", "", "table",
                                     "step", "csv", "constant", "linear", "a.*", "*.*", "2 parsec"]))
values = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                       st.dictionaries(st.sampled_from(KEYS), inner, max_size=5)),
                      max_leaves=25)


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(doc=st.dictionaries(st.sampled_from(KEYS), values, max_size=6))
def test_parser_raises_only_scenario_errors(doc, tmp_path_factory):
    path = tmp_path_factory.getbasetemp() / "fuzz.toml"
    try:
        sc = parse_scenario(toml(doc), path)
    except ScenarioError as exc:
        assert str(exc).startswith(str(path)) or str(exc).startswith("--")
        assert "\n" not in str(exc)
        return
    assert sc.experiment.n_steps >= 1 and sc.experiment.step > 0


@settings(max_examples=200, deadline=None)
@given(text=st.text(max_size=200))
def test_arbitrary_text_never_crashes_the_parser(text, tmp_path_factory):
    path = tmp_path_factory.getbasetemp() / "text.toml"
    try:
        parse_scenario(text, path)
    except ScenarioError:
        pass


# -- sources sampled on the grid agree with a direct reading of their definition ------
@settings(max_examples=200, deadline=None)
@given(times=st.lists(st.integers(0, 200), min_size=1, max_size=8).map(sorted),
       data=st.data(), n=st.integers(1, 300), linear=st.booleans())
def test_table_sources_match_their_definition(times, data, n, linear):
    import numpy as np

    from orchestrator.scenario import Source
    from orchestrator.signals import sample, time_grid

    h = 1e-3
    tt = [k * h for k in times]                 # breakpoints on grid points, as written in files
    vals = data.draw(st.lists(st.floats(-1e3, 1e3), min_size=len(tt), max_size=len(tt)))
    src = Source(("a", "u"), "table", "k", times=tt, values=vals, interpolation="linear" if linear else "previous")
    t = time_grid(0.0, h, n)
    got = sample(src, t, h)
    for k, tk in enumerate(t):
        if linear:
            want = float(np.interp(tk, tt, vals))
        else:
            idx = [i for i, b in enumerate(times) if b <= k]   # breakpoints at or before step k
            want = vals[idx[-1]] if idx else vals[0]
        assert got[k] == want
