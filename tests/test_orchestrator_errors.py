"""Bad input: exit status 2 and one line naming the file, the key and the value."""
from __future__ import annotations

from orch_helpers import chain, write_scenario

pytest_plugins = ("orch_support",)  # the test_fmus fixture

from orchestrator.cli import main


def cli(capsys, *argv):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def bad(capsys, *argv, expect: list[str]):
    rc, _, err = cli(capsys, *argv)
    lines = err.strip().splitlines()
    assert rc == 2, err
    assert len(lines) == 1 and "Traceback" not in err, err
    for piece in expect:
        assert piece in lines[0], f"{piece!r} not in {lines[0]!r}"
    return lines[0]


def make(tmp_path, fmus, text, name="scenario.toml"):
    return write_scenario(tmp_path, fmus, text, name)


def test_malformed_toml_names_the_line(tmp_path, test_fmus, capsys):
    sc = make(tmp_path, test_fmus, chain().replace('ordering = "gauss-seidel"', 'ordering = gauss-seidel'))
    bad(capsys, "check", sc, expect=[str(sc), "malformed TOML", "line 5"])


def test_unknown_component_suggests(tmp_path, test_fmus, capsys):
    sc = make(tmp_path, test_fmus, chain().replace('to = "g1.u"', 'to = "gg1.u"'))
    bad(capsys, "check", sc, expect=[str(sc), "connections[0].to", "'gg1.u'", "unknown component", "did you mean 'g1'"])


def test_unknown_variable_suggests(tmp_path, test_fmus, capsys):
    sc = make(tmp_path, test_fmus, chain().replace('from = "integ.y"', 'from = "integ.yy"'))
    bad(capsys, "check", sc, expect=[str(sc), "connections[0].from", "'integ.yy'", "no variable 'yy'",
                                     "did you mean 'y'"])


def test_input_driven_by_two_connections(tmp_path, test_fmus, capsys):
    sc = make(tmp_path, test_fmus, chain() + '\n[[connections]]\nfrom = "integ.y"\nto = ["g2.u"]\n')
    bad(capsys, "check", sc, expect=[str(sc), "connections[2].to", "'g2.u'", "driven twice", "connections[1]"])


def test_input_driven_by_connection_and_source(tmp_path, test_fmus, capsys):
    sc = make(tmp_path, test_fmus, chain().replace('"integ.u" = 1.0', '"integ.u" = 1.0\n"g1.u" = 2.0'))
    bad(capsys, "check", sc, expect=[str(sc), 'sources."g1.u"', "driven twice", "connections[0]"])


def test_output_as_target(tmp_path, test_fmus, capsys):
    sc = make(tmp_path, test_fmus, chain().replace('to = "g2.u"', 'to = "g2.y"'))
    bad(capsys, "check", sc, expect=[str(sc), "connections[1].to", "'g2.y'", "is an output", "not an input",
                                     "(inputs: u)"])


def test_input_as_source(tmp_path, test_fmus, capsys):
    sc = make(tmp_path, test_fmus, chain().replace('from = "g1.y"', 'from = "g1.u"'))
    bad(capsys, "check", sc, expect=["connections[1].from", "'g1.u'", "is an input", "not an output"])


def test_missing_fmu_file(tmp_path, test_fmus, capsys):
    sc = make(tmp_path, test_fmus, chain().replace('fmu = "@Gain@"\nparameters = { k = 2.0 }',
                                                   'fmu = "nowhere/Gain.fmu"\nparameters = { k = 2.0 }', 1))
    bad(capsys, "check", sc, expect=[str(sc), "components.g1.fmu", "nowhere/Gain.fmu", "FMU file not found"])


def test_type_mismatch(tmp_path, test_fmus, capsys):
    text = chain() + '\n[components.f]\nfmu = "@FaultInjector@"\n\n[[connections]]\nfrom = "integ.y"\nto = "f.flag"\n'
    bad(capsys, "check", make(tmp_path, test_fmus, text),
        expect=["connections[2].to", "'f.flag'", "type mismatch", "integ.y is Real", "f.flag is Integer"])


def test_unit_mismatch_in_a_connection(tmp_path, test_fmus, plant_fmu, capsys):
    text = f"""
    [experiment]
    stop = 0.01
    step = 0.001
    [components.plant]
    fmu = "{plant_fmu}"
    [components.g]
    fmu = "@Gain@"
    [[connections]]
    from = "plant.theta"
    to = "g.u"
    """
    bad(capsys, "check", make(tmp_path, test_fmus, text),
        expect=["connections[0].to", "'g.u'", "unit mismatch", "plant.theta is in 'rad'", "g.u is in '1'"])


def test_unit_mismatch_in_a_value(tmp_path, test_fmus, capsys):
    sc = make(tmp_path, test_fmus, chain().replace("k = 2.0", 'k = "2 deg"'))
    bad(capsys, "check", sc, expect=[str(sc), "components.g1.parameters.k", "'2 deg'", "unit mismatch", "'rad'"])


def test_unknown_unit(tmp_path, test_fmus, capsys):
    sc = make(tmp_path, test_fmus, chain().replace("k = 2.0", 'k = "2 degs"'))
    # not a quantity, so a String; the Real parameter refuses it
    bad(capsys, "check", sc, expect=["components.g1.parameters.k", "'2 degs'", "is Real"])


def test_non_positive_step(tmp_path, test_fmus, capsys):
    bad(capsys, "check", make(tmp_path, test_fmus, chain(step=0.0)), expect=["experiment.step", "= 0.0", "must be > 0"])
    bad(capsys, "check", make(tmp_path, test_fmus, chain(step=-1e-3)), expect=["experiment.step", "-0.001", "> 0"])


def test_stop_before_start(tmp_path, test_fmus, capsys):
    sc = make(tmp_path, test_fmus, chain().replace("stop = 0.01", "start = 1.0\nstop = 0.5"))
    bad(capsys, "check", sc, expect=[str(sc), "experiment.stop", "= 0.5", "after experiment.start = 1.0"])


def test_not_a_whole_number_of_steps(tmp_path, test_fmus, capsys):
    bad(capsys, "check", make(tmp_path, test_fmus, chain(stop=0.0105)),
        expect=["experiment.stop", "0.0105", "not a whole number of steps", "10.5"])


def test_whole_number_within_tolerance_is_accepted(tmp_path, test_fmus, capsys):
    # 0.3 / 0.1 is 2.9999999999999996 in floating point: a whole number within 1e-9
    rc, out, err = cli(capsys, "check", make(tmp_path, test_fmus, chain(stop=0.3, step=0.1)))
    assert rc == 0, err
    assert "3 steps" in out


def test_unknown_key_suggests(tmp_path, test_fmus, capsys):
    sc = make(tmp_path, test_fmus, chain().replace("stop = 0.01", "stop = 0.01\nstpo = 1"))
    bad(capsys, "check", sc, expect=[str(sc), "experiment.stpo", "unknown key", "did you mean 'stop'"])


def test_bad_ordering(tmp_path, test_fmus, capsys):
    bad(capsys, "check", make(tmp_path, test_fmus, chain(ordering="jacobbi")),
        expect=["experiment.ordering", "'jacobbi'", "did you mean 'jacobi'"])


def test_missing_csv_source(tmp_path, test_fmus, capsys):
    sc = make(tmp_path, test_fmus, chain().replace('"integ.u" = 1.0', '"integ.u" = { type = "csv", file = "no.csv" }'))
    bad(capsys, "check", sc, expect=[str(sc), 'sources."integ.u".file', "'no.csv'", "CSV file not found"])


def test_bad_override_syntax_and_target(tmp_path, test_fmus, capsys):
    sc = make(tmp_path, test_fmus, chain())
    bad(capsys, "check", sc, "--param", "g1k=2", expect=["--param", "'g1k=2'", "component.variable=value"])
    bad(capsys, "check", sc, "--param", "g11.k=2", expect=["--param", "g11.k", "unknown component", "did you mean 'g1'"])
    bad(capsys, "check", sc, "--start", "g1.k=2", expect=["--start g1.k", "g1.k is a parameter", "not an input"])
    bad(capsys, "check", sc, "--fmu", "g1=/nowhere/X.fmu", expect=["--fmu", "/nowhere/X.fmu", "FMU file not found"])


def test_info_on_a_missing_fmu(capsys, tmp_path):
    bad(capsys, "info", tmp_path / "X.fmu", expect=[str(tmp_path / "X.fmu"), "FMU file not found"])


def test_run_exits_2_on_bad_input_before_stepping(tmp_path, test_fmus, capsys):
    sc = make(tmp_path, test_fmus, chain().replace('to = "g2.u"', 'to = "g2.y"'))
    bad(capsys, "run", sc, "--out", tmp_path / "out", expect=["is an output"])
    assert not (tmp_path / "out").exists()


# -- swapping a block: the new FMU must fit -----------------------------------------
SWAP = """
[experiment]
stop = 0.01
step = 0.001
[components.src]
fmu = "@Integrator@"
[components.g]
fmu = "@Gain@"
{params}
[sources]
"src.u" = 1.0
[[connections]]
from = "src.y"
to = "g.u"
[record]
variables = ["g.y"]
"""


def test_swap_missing_variable(tmp_path, test_fmus, capsys):
    sc = make(tmp_path, test_fmus, SWAP.format(params="parameters = { k = 2.0 }"))
    assert cli(capsys, "check", sc)[0] == 0
    bad(capsys, "check", sc, "--fmu", f"g={test_fmus['UnitDelay']}",
        expect=[str(sc), "components.g.parameters.k", "component g (UnitDelay.fmu) has no variable 'k'"])


def test_swap_wrong_causality(tmp_path, test_fmus, capsys):
    sc = make(tmp_path, test_fmus, SWAP.format(params="parameters = { k = 2.0 }"))
    # the Product has the Gain's variables, but its k is an input
    bad(capsys, "check", sc, "--fmu", f"g={test_fmus['Product']}",
        expect=[str(sc), "components.g.parameters.k", "g.k is an input of Product.fmu, not a parameter"])
    sc2 = make(tmp_path, test_fmus, SWAP.format(params="").replace('variables = ["g.y"]', 'variables = ["g.k"]'),
               name="s2.toml")
    bad(capsys, "check", sc2, expect=["record.variables[0]", "'g.k'", "g.k is a parameter", "not an output or an input"])
    assert cli(capsys, "check", sc2, "--fmu", f"g={test_fmus['Product']}")[0] == 0


def test_swap_wrong_unit(tmp_path, test_fmus, plant_fmu, capsys):
    sc = make(tmp_path, test_fmus, SWAP.format(params="").replace('variables = ["g.y"]', 'variables = ["g.u"]'))
    bad(capsys, "check", sc, "--fmu", f"g={plant_fmu}",
        expect=["connections[0].to", "'g.u'", "unit mismatch", "src.y is in '1'", "g.u is in 'V'"])


def test_swap_then_run_with_params(tmp_path, test_fmus, capsys):
    sc = make(tmp_path, test_fmus, SWAP.format(params="parameters = { k = 2.0 }"))
    rc, _, err = cli(capsys, "run", sc, "--fmu", f"src={test_fmus['UnitDelay']}", "--param", "src.y0=4",
                       "--param", "g.k=0.5", "--out", tmp_path / "o", "--quiet")
    assert rc == 0, err
    import json
    meta = json.loads((tmp_path / "o" / "scenario.json").read_text())
    assert meta["components"]["src"]["model_name"] == "UnitDelay"
    assert meta["components"]["g"]["parameters"]["k"] == 0.5
    assert (tmp_path / "o" / "scenario.csv").read_text().splitlines()[1] == "0.0,2.0"


def test_integer_parameter_given_a_fraction(tmp_path, test_fmus, capsys):
    text = chain() + '\n[components.f]\nfmu = "@FaultInjector@"\nparameters = { mode = 2.5 }\n'
    bad(capsys, "check", make(tmp_path, test_fmus, text),
        expect=["components.f.parameters.mode", "= 2.5", "is Integer; expected a whole number"])


def test_run_prints_a_summary(tmp_path, test_fmus, capsys):
    rc, out, err = cli(capsys, "run", make(tmp_path, test_fmus, chain()), "--out", tmp_path / "o")
    assert rc == 0, err
    assert "10 steps" in out and "11 rows" in out and str(tmp_path / "o" / "scenario.csv") in out


def test_fmu_without_a_binary_for_this_platform(tmp_path, test_fmus, capsys):
    import zipfile

    foreign = tmp_path / "Foreign.fmu"
    with zipfile.ZipFile(test_fmus["Gain"]) as src, zipfile.ZipFile(foreign, "w") as dst:
        for item in src.infolist():
            name = item.filename.replace("binaries/linux64/", "binaries/win64/")
            dst.writestr(name, src.read(item.filename))
    sc = make(tmp_path, test_fmus, chain())
    bad(capsys, "check", sc, "--fmu", f"g1={foreign}",
        expect=["--fmu", str(foreign), "has no binaries/linux64/Gain.so", "binaries for: win64"])
