"""The Gamma study and the ablations (issue 6, items 5 and 6): computed (study_results.py),
rendered (study_report.py) and written here.

    from orchestrator.analysis.study import main
    main(Path("results/study"))        # or: slfm study

``gamma_study`` writes ``gamma_study.md`` and ``gamma.png``, ``ablations`` writes
``ablations.md``.
"""
from __future__ import annotations

import time
from pathlib import Path

from .study_report import render_ablations, render_gamma_study
from .study_results import _NATIVE, LOOP_GAMMAS, ROOT, compute_ablations, compute_gamma_study


def gamma_study(out_dir: Path, quiet: bool = True, gammas=LOOP_GAMMAS) -> str:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    text = render_gamma_study(compute_gamma_study(out_dir, quiet, gammas))
    (out_dir / "gamma_study.md").write_text(text)
    return text


def ablations(out_dir: Path, quiet: bool = True) -> str:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    text = render_ablations(compute_ablations(quiet))
    (out_dir / "ablations.md").write_text(text)
    return text


def main(out_dir: Path | None = None, quiet: bool = True, native: bool = False) -> int:
    """``native``: every run on the native twins of the FMUs (orchestrator/native.py)."""
    out_dir = Path(out_dir) if out_dir is not None else ROOT / "results" / "study"
    _NATIVE[0] = bool(native)
    t0 = time.perf_counter()
    text_g = gamma_study(out_dir, quiet=quiet)
    print(text_g)
    text_a = ablations(out_dir, quiet=quiet)
    print(text_a)
    print(f"study: wrote {out_dir / 'gamma_study.md'}, {out_dir / 'gamma.png'}, {out_dir / 'ablations.md'} "
          f"in {time.perf_counter() - t0:.0f} s")
    return 0   # a run that fails or goes unstable is a result of the study, not an error


if __name__ == "__main__":
    import sys

    sys.exit(main(Path(sys.argv[1]) if len(sys.argv) > 1 else None, quiet=False))
