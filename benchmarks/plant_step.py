"""Time per 1 ms step of the flexible-link plant, three ways.

    python benchmarks/plant_step.py [--steps N] [--repeat R]

1. the Python model directly (PlantModel.step),
2. the Python FMU (fmus/FlexibleLinkPlant.fmu) through fmpy,
3. the native FMU (fmus/native/FlexibleLinkPlant.fmu) through fmpy,
4. the native FMU in the C host of tests/c/host.c (no Python in the loop;
   skipped without a C compiler): what a Modelica or Simulink tool pays.

Each FMU step is what a master does per communication step: fmi2SetReal of
the voltage, fmi2DoStep, fmi2GetReal of the outputs.  The voltage is a pulse
out and back, so the friction's step halving is exercised as in a real run.
The best of R repeats is reported (the machine is shared).
"""
from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi2 import FMU2Slave  # noqa: E402

from components.params import Physical  # noqa: E402
from components.plant.model import PlantModel  # noqa: E402

H = 1e-3
OUTPUTS = ("theta", "dtheta", "alpha", "dalpha", "y", "f_e", "theta_meas", "alpha_meas", "u_applied")


def pulse(t: float) -> float:
    return 2.0 if 0.1 <= t < 0.4 else (-2.0 if 0.6 <= t < 0.9 else 0.0)


def bench_model(steps: int) -> float:
    m = PlantModel(Physical())
    m.step(H, 0.0)  # the first step builds the schemes; not what is being measured
    t0 = time.perf_counter()
    for k in range(steps):
        m.step(H, pulse((k % 2000) * H))
    return (time.perf_counter() - t0) / steps


def bench_fmu(path: Path, steps: int) -> float:
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    d = extract(str(path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="bench")
    try:
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        u, outs = [vr["u"]], [vr[n] for n in OUTPUTS]
        fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=H)
        t0 = time.perf_counter()
        for k in range(1, steps + 1):
            fmu.setReal(u, [pulse((k % 2000) * H)])
            fmu.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
            fmu.getReal(outs)
        dt = (time.perf_counter() - t0) / steps
        fmu.terminate()
        fmu.freeInstance()
    finally:
        shutil.rmtree(d, ignore_errors=True)
    return dt


def bench_c_host(path: Path, steps: int) -> float | None:
    import fmpy

    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        return None
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    with tempfile.TemporaryDirectory(prefix="slfm_bench_") as td:
        td = Path(td)
        exe = td / "host"
        subprocess.run([cc, "-O2", "-ffp-contract=off", f"-I{Path(fmpy.__file__).parent / 'c-code'}",
                        str(ROOT / "tests" / "c" / "host.c"), "-o", str(exe), "-ldl"], check=True)
        with zipfile.ZipFile(path) as zf:
            zf.extractall(td / "fmu")

        def run(n: int) -> float:
            script = td / "script.txt"
            # the host's PD law stands in for the pulse; one output recorded per step
            script.write_text(f"fmu plant {td / 'fmu'} {md.coSimulation.modelIdentifier} {md.guid}\n"
                              f"pd plant {vr['theta']} {vr['dtheta']} {vr['u']} 20 0.5 -0.3\n"
                              f"record plant {vr['theta']}\nrun {H!r} {n} {td / 'out.csv'}\n")
            t0 = time.perf_counter()
            subprocess.run([str(exe), str(script)], check=True, capture_output=True)
            return time.perf_counter() - t0

        # the difference of two runs removes process start and model set-up
        return (run(10 * steps) - run(0)) / (10 * steps)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    fmus = ROOT / "fmus"
    py_fmu, native_fmu = fmus / "FlexibleLinkPlant.fmu", fmus / "native" / "FlexibleLinkPlant.fmu"
    if not (py_fmu.is_file() and native_fmu.is_file()):
        from components.fmi.build import build_all

        build_all(fmus, ["FlexibleLinkPlant"])
    rows = [
        ("Python model (PlantModel.step)", lambda: bench_model(args.steps)),
        ("Python FMU via fmpy", lambda: bench_fmu(py_fmu, args.steps)),
        ("native FMU via fmpy", lambda: bench_fmu(native_fmu, args.steps)),
    ]
    print(f"flexible-link plant, 3 modes, h = 1 ms, {args.steps} steps, best of {args.repeat}")
    rows.append(("native FMU in the C host", lambda: bench_c_host(native_fmu, args.steps)))
    for name, fn in rows:
        times = [fn() for _ in range(args.repeat)]
        if None in times:
            print(f"  {name:32s}   (no C compiler)")
            continue
        print(f"  {name:32s} {min(times) * 1e6:9.1f} us/step")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
