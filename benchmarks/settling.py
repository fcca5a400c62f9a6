"""Does the arm settle between moves (issue 16)?  The paper's three scenarios through
the built FMUs (five FMUs, observer in the loop, default sensor noise and encoder
quantiser), with the new default TTARC design, the first design for issue 16 (a
dead zone on the force, docs/settling.md) and the old one, and the linearised
sampled loop that explains the difference.  ``--native`` runs the native set.  Prints the numbers quoted in
docs/settling.md.

    .venv/bin/python benchmarks/settling.py            # scenarios and the linear analysis
    .venv/bin/python benchmarks/settling.py --linear   # the linear analysis only (1 s)
    .venv/bin/python benchmarks/settling.py --native --param ttarc.k1=7   # one lever (docs/settling.md)
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from components.params import Physical  # noqa: E402
from components.plant.model import PlantModel  # noqa: E402
from components.trajectory.model import TrajectoryModel  # noqa: E402
from components.ttarc.analysis import friction_describing_function, sampled_loop_poles  # noqa: E402
from components.ttarc.model import FIRST_DESIGN, OLD_DESIGN, Gains, TTARCModel, first_design, old_design  # noqa: E402
from orchestrator.analysis.metrics import contact_metrics, free_motion_metrics, settling_metrics  # noqa: E402
from orchestrator.api import run_scenario  # noqa: E402
from orchestrator.native import with_native  # noqa: E402
from orchestrator.scenario import load_scenario  # noqa: E402

SCENARIOS = (("free_motion", None), ("paper_soft", 5.0), ("paper_stiff", 2.0))
DESIGNS = (("new (defaults)", {}), ("first", FIRST_DESIGN), ("old", OLD_DESIGN))
GAINS = {"new (defaults)": Gains(), "first": first_design(), "old": old_design()}


def linear() -> None:
    print("linearised sampled loop (3-mode plant, h = 1 ms, adaptation frozen): the least damped poles")
    for label, _kw in DESIGNS:
        for hub, slope in (("hub sliding (friction saturated)", 0.0), ("hub at rest (tanh friction linear)", 1.0)):
            lam = sampled_loop_poles(GAINS[label], Physical(), friction_slope=slope)
            pairs = sorted((x for x in lam if x.imag > 1.0 and abs(x.imag) < 200), key=lambda x: -x.real)[:2]
            print(f"  {label:15s} {hub:36s} " + "  ".join(f"{x.real:6.2f} {x.imag:+6.1f}j 1/s" for x in pairs))


def describing_function(omega: float = 25.3) -> None:
    print(f"\nnet Coulomb torque on the hub, hub velocity A sin({omega} t): equivalent damping Re N [N m s/rad] "
          f"(kappa_2 + b_v = {Physical().kappa_2 + Physical().b_v:.3f})")
    print("  A [rad/s]   plant friction alone   plant - held compensation tanh(lambda_v theta'(t_k))")
    for a in (0.002, 0.005, 0.02, 0.1, 0.5):
        print(f"  {a:9.3f}   {friction_describing_function(a, omega, compensated=False).real:20.4f}   "
              f"{friction_describing_function(a, omega).real:.2e}")


def long_rest() -> None:
    """One move, then 6 s at rest: pure models, ideal state sensing, no noise."""
    traj = TrajectoryModel(half_period=20.0)
    end = traj.t_first + traj.move_duration
    print(f"\none move, then rest (pure models, ideal sensing, no noise): alpha p2p [deg] in 0.5 s windows from "
          f"{end:.3f} s, and the decay rate of the fit")
    cases = (("old design", old_design(), Physical()), ("old, adapt_on = 0", old_design(adapt_on=0), Physical()),
             ("old, adapt_on = 0, A_f = 0", old_design(adapt_on=0), Physical(A_f=0.0)),
             ("new (defaults)", Gains(), Physical()),
             ("new, friction_on_reference = 1", Gains(friction_on_reference=1), Physical()),
             ("same, gamma_d = 0", Gains(friction_on_reference=1, rates=Gains().rates[:6] + (0.0,)), Physical()))
    for label, g, p in cases:
        plant, ctrl = PlantModel(p, n_modes=3, seed=0), TTARCModel(p, g)
        h = 1e-3
        n = int((end + 6.0) / h) + 1
        alpha = np.zeros(n)
        for k in range(n):
            r = traj.evaluate(k * h)
            o = ctrl.step(h, *r, plant.theta, plant.dtheta, plant.alpha, plant.dalpha, 0.0)
            alpha[k] = plant.alpha
            plant.step(h, o.u)
        t = np.arange(n) * h
        p2p = [float(np.ptp(alpha[(t >= end + a) & (t < end + a + 0.5)])) for a in np.arange(0.0, 6.0, 0.5)]
        w = np.arange(len(p2p)) * 0.5
        ok = np.array(p2p) > 1e-5
        rate = float(np.polyfit(w[ok][:6], np.log(np.array(p2p)[ok][:6]), 1)[0]) if ok.sum() >= 2 else math.nan
        print(f"  {label:32s} " + " ".join(f"{math.degrees(x):.3f}" for x in p2p[:8]) + f"   {rate:+.2f} 1/s")


def scenarios(native: bool = False, seed: int | None = None, param: dict | None = None) -> None:
    """The three designs, or with ``param`` only the defaults with those overrides (full names)."""
    designs = ((("defaults + --param", {}),) if param else DESIGNS)
    print(f"{'scenario':12s} {'design':15s} {'rest alpha p2p [deg]':28s} {'rest u p2p [V]':24s} "
          f"{'RMS e_r':>9s} {'RMS y-y_d':>9s}  force error [%]")
    for name, K_d in SCENARIOS:
        for label, kw in designs:
            path = ROOT / "scenarios" / f"{name}.toml"
            over = {"param": {**{f"ttarc.{k}": v for k, v in kw.items()}, **(param or {})}}
            if seed is not None:
                over["seed"] = seed
            if native:
                over = with_native(over, load_scenario(path))
            r = run_scenario(path, over)
            st = settling_metrics(r.data)
            fm = free_motion_metrics(r.data)
            err = ([f"{m.error_pct:+.2f}" for m in contact_metrics(r.data, K_d=K_d, gamma=0.5)] if K_d else [])
            print(f"{name:12s} {label:15s} {' '.join(f'{math.degrees(a):.3f}' for a in st.alpha_p2p):28s} "
                  f"{' '.join(f'{u:.3f}' for u in st.u_p2p):24s} {fm.tracking_rms:9.2e} {fm.tip_rms:9.2e}  "
                  f"{' '.join(err)}", flush=True)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--linear", action="store_true", help="the linear analysis only")
    ap.add_argument("--native", action="store_true", help="the scenarios on the native set (docs/native.md)")
    ap.add_argument("--seed", type=int, help="replace the scenarios' seed")
    ap.add_argument("--param", action="append", default=[], metavar="COMP.VAR=VALUE",
                    help="run only the defaults with this override (repeatable), e.g. ttarc.k1=7")
    args = ap.parse_args()
    param = {}
    for item in args.param:
        key, sep, value = item.partition("=")
        try:
            param[key] = float(value)
        except ValueError:
            sep = ""
        if not sep or "." not in key:
            ap.error(f"--param {item!r}: must be comp.var=number")
    np.set_printoptions(precision=3)
    if param:
        scenarios(args.native, args.seed, param)
        sys.exit(0)
    linear()
    describing_function()
    if not args.linear:
        long_rest()
        scenarios(args.native, args.seed)
