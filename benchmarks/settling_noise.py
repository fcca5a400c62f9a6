"""Where the voltage at rest comes from (issue 16, docs/settling.md, "The voltage floor at
rest").  free_motion with the paper's sensors, the TTARC's inputs recorded:

1. the law replayed on them, u split by term, the p2p of each term and its share of
   the variance of u in the rest windows;
2. the estimate errors (EKF minus plant) in the rest windows, their cross-spectra, and
   the linearised sampled loop from those errors to u and to the hub rate: the
   predicted std of u and theta' against the simulated ones;
3. the same run without sensor noise: u p2p and |theta'| per quarter of each window.

    .venv/bin/python benchmarks/settling_noise.py            # native set, about 10 s
    .venv/bin/python benchmarks/settling_noise.py --python   # the Python FMUs, about a minute
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np
from scipy.signal import csd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from components.params import Physical  # noqa: E402
from components.ttarc.analysis import NOISE_CHANNELS, sampled_loop  # noqa: E402
from components.ttarc.model import Gains, TTARCModel  # noqa: E402
from orchestrator.analysis.metrics import settling_metrics  # noqa: E402
from orchestrator.api import run_scenario  # noqa: E402
from orchestrator.native import with_native  # noqa: E402
from orchestrator.scenario import load_scenario  # noqa: E402

INPUTS = ("y_r", "dy_r", "ddy_r", "theta", "dtheta", "alpha", "dalpha", "f_e", "ddy_d")
TRUE = {"theta": "plant.theta", "dtheta": "plant.dtheta", "alpha": "plant.alpha", "dalpha": "plant.dalpha"}
H = 1e-3
NOISE_OFF = {"plant.alpha_noise": 0.0, "plant.theta_resolution": 0.0}


def run(native: bool, seed: int | None, param: dict | None = None) -> np.ndarray:
    path = ROOT / "scenarios" / "free_motion.toml"
    sc = load_scenario(path)
    extra = [("ttarc", v) for v in INPUTS] + [tuple(TRUE[k].split(".")) for k in TRUE]
    sc.record = dataclasses.replace(sc.record, patterns=list(sc.record.patterns) + extra)
    over: dict = {"param": dict(param or {})}
    if seed is not None:
        over["seed"] = seed
    if native:
        over = with_native(over, sc)
    return run_scenario(sc, over).data


def windows(data: np.ndarray) -> list[np.ndarray]:
    t = data["time"]
    return [(t >= a) & (t < b) for a, b in settling_metrics(data).windows]


def split(data: np.ndarray) -> None:
    """Replay the default law on the recorded inputs; u = sum of the terms below."""
    g = Gains()
    m = TTARCModel(Physical(), g)
    n = len(data)
    names = ("y_r''", "-k1 e'", "u_s", "z'' (fast loop)", "alpha", "theta'", "alpha'", "friction", "f_e", "d")
    terms = np.zeros((n, len(names)))
    u = np.zeros(n)
    for k in range(n):
        x = [float(data[f"ttarc.{v}"][k]) for v in INPUTS]
        out, phi = m.evaluate(*x[:8], ddy_d=x[8])
        th, k_u = np.array(out.estimates), out.estimates[0]
        u_s = -g.k_r * out.s - g.h_s * min(1.0, max(-1.0, out.s / g.eps))
        model = -th[1:] * phi[1:]
        ddz = out.u_fast * k_u
        rest = (out.u_slow + out.u_fast) * k_u - (x[2] + ddz + u_s + model.sum())
        terms[k] = np.concatenate([[x[2], rest, u_s, ddz], model]) / k_u
        u[k] = out.u
        m.step(H, *x[:8], ddy_d=x[8])
    # the recorded u of row k+1 is the one computed from the inputs of row k
    print(f"replayed law against the recorded u: max |difference| {np.max(np.abs(u[:-1] - data['ttarc.u'][1:])):.1e} V")
    # terms[k] make the u recorded at row k + 1: shift them onto the metric's rows
    terms, u = np.roll(terms, 1, axis=0), data["ttarc.u"]
    sel = windows(data)
    print("u split by term in the rest windows: p2p [V] per window, and the term's share of var(u), "
          "cov(term, u)/var(u)")
    print(f"  {'u':16s} " + " ".join(f"{np.ptp(u[s]):5.3f}" for s in sel))
    for i, name in enumerate(names):
        share = np.mean([np.cov(terms[s, i], u[s])[0, 1] / np.var(u[s], ddof=1) for s in sel])
        print(f"  {name:16s} " + " ".join(f"{np.ptp(terms[s, i]):5.3f}" for s in sel) + f"   share {share:+.2f}")


def floor(data: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Estimate-error spectra times the linearised loop against the simulated std."""
    sel = windows(data)
    err = np.stack([data[f"ttarc.{c}"] - data[TRUE[c]] for c in NOISE_CHANNELS], axis=1)
    print("\nestimate errors in the rest windows (EKF minus plant), std: "
          + ", ".join(f"{c} {np.mean([err[s, i].std() for s in sel]):.2e}" for i, c in enumerate(NOISE_CHANNELS)))
    nper = 256
    f = None
    S = 0.0
    for s in sel:
        e = err[s]
        block = np.empty((nper // 2 + 1, 4, 4), complex)
        for i in range(4):
            for j in range(4):
                f, block[:, i, j] = csd(e[:, i], e[:, j], fs=1 / H, nperseg=nper, detrend="linear")
        S = S + block / len(sel)
    df = f[1] - f[0]
    u_sim = np.mean([data["ttarc.u"][s].std() for s in sel])
    v_sim = np.mean([data["plant.dtheta"][s].std() for s in sel])
    print(f"simulated std in the rest windows: u {u_sim:.4f} V, hub rate theta' {v_sim:.4f} rad/s")
    g = Gains()
    bands = ((0, 2), (2, 10), (10, 40), (40, 500))
    for label, fs, cs in (("hub at rest (friction and compensation linear)", 1.0, 1.0),
                          ("hub sliding (both saturated)", 0.0, 0.0)):
        loop = sampled_loop(g, Physical(), friction_slope=fs, compensation_slope=cs, offset_rate=g.rates[-1])
        tu, tv = loop.response(f)
        pu = np.real(np.einsum("fi,fij,fj->f", tu, S, tu.conj()))
        pv = np.real(np.einsum("fi,fij,fj->f", tv, S, tv.conj()))
        each = [np.sqrt(np.sum(np.abs(tu[:, i]) ** 2 * np.real(S[:, i, i])) * df) for i in range(4)]
        each_v = [np.sqrt(np.sum(np.abs(tv[:, i]) ** 2 * np.real(S[:, i, i])) * df) for i in range(4)]
        print(f"  linear loop, {label}: std u {np.sqrt(pu.sum() * df):.4f} V, theta' {np.sqrt(pv.sum() * df):.4f} rad/s")
        print("    u std by channel alone: " + ", ".join(f"{c} {x:.4f}" for c, x in zip(NOISE_CHANNELS, each)))
        print("    theta' std by channel alone: " + ", ".join(f"{c} {x:.4f}" for c, x in zip(NOISE_CHANNELS, each_v)))
        print("    share of u's variance by band: " + ", ".join(
            f"{a}-{b} Hz {pu[(f >= a) & (f < b)].sum() / pu.sum():.2f}" for a, b in bands))
        at = [int(np.argmin(np.abs(f - x))) for x in (4.0, 8.0, 20.0)]
        print("    |u / error| at " + ", ".join(f"{f[i]:.1f}" for i in at) + " Hz: " + "; ".join(
            f"{c} " + " ".join(f"{abs(tu[i, j]):.3g}" for i in at) for j, c in enumerate(NOISE_CHANNELS)))
    return S, f


def gains_scan(S: np.ndarray, f: np.ndarray) -> None:
    """The same error spectra through the loop with other gains: what the floor costs."""
    df = f[1] - f[0]
    print("\nthe same estimate errors through the loop with other gains: predicted std of u [V] at rest / "
          "sliding, theta' [rad/s] at rest, and the least damped pair (hub sliding)")
    for label, kw in (("defaults", {}), ("mu_f 0.2", {"mu_f": 0.2}), ("mu_f 0.1", {"mu_f": 0.1}),
                      ("fast_on 0", {"fast_on": 0}), ("k1 10", {"k1": 10.0}), ("k1 5", {"k1": 5.0}),
                      ("k_r 15", {"k_r": 15.0}), ("gamma_d 1000", {"rates": Gains().rates[:6] + (1000.0,)}),
                      ("Gamma 0.25", {"Gamma": 0.25}), ("alpha' error/2", None)):
        g = Gains(**(kw or {}))
        S_used = S
        if kw is None:   # the observer's alpha' error halved, its correlations kept
            scale = np.array([1.0, 1.0, 1.0, 0.5])
            S_used = S * np.outer(scale, scale)
        out = []
        for fs in (1.0, 0.0):
            loop = sampled_loop(g, Physical(), friction_slope=fs, compensation_slope=fs, offset_rate=g.rates[-1])
            tu, tv = loop.response(f)
            out.append(np.sqrt(np.real(np.einsum("fi,fij,fj->f", tu, S_used, tu.conj())).sum() * df))
            if fs == 1.0:
                v = np.sqrt(np.real(np.einsum("fi,fij,fj->f", tv, S_used, tv.conj())).sum() * df)
            else:
                lam = np.log(np.linalg.eigvals(loop.Phi[:-1, :-1]).astype(complex)) / H
                pair = max((x for x in lam if 1.0 < x.imag < 200), key=lambda x: x.real)
        print(f"  {label:13s} u {out[0]:.4f} / {out[1]:.4f}   theta' {v:.4f}   {pair.real:6.2f} {pair.imag:+6.1f}j 1/s")


def quiet(data: np.ndarray) -> None:
    t = data["time"]
    print("\nno sensor noise (plant.alpha_noise = 0, plant.theta_resolution = 0): per rest window, "
          "u p2p [V] and max |theta'| [rad/s] in each quarter")
    for a, b in settling_metrics(data).windows:
        q = np.linspace(a, b, 5)
        parts = [(t >= q[i]) & (t < q[i + 1]) for i in range(4)]
        print(f"  {a:6.3f} s  u " + " ".join(f"{np.ptp(data['ttarc.u'][p]):.3f}" for p in parts)
              + "   theta' " + " ".join(f"{np.max(np.abs(data['plant.dtheta'][p])):.4f}" for p in parts)
              + f"   window u p2p {np.ptp(data['ttarc.u'][(t >= a) & (t < b)]):.3f}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--python", action="store_true", help="the Python FMUs instead of the native set")
    ap.add_argument("--seed", type=int, help="replace the scenario's seed")
    args = ap.parse_args()
    data = run(not args.python, args.seed)
    split(data)
    gains_scan(*floor(data))
    quiet(run(not args.python, args.seed, NOISE_OFF))
    p = Physical()
    print(f"\nthe Coulomb compensation at full slide: A_f/kappa_1 = {p.A_f / p.kappa_1:.3f} V "
          f"(a reversal {2 * p.A_f / p.kappa_1:.3f} V); its linear range |theta'| < 1/lambda_v = {1 / p.lambda_v} rad/s")

