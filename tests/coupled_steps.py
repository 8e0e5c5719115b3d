"""The complete model's step coefficients on every shipped slew and the unfold rate sweep,
kept in ``tests/data/coupled_steps.npz`` for ``tests/test_coupled_step.py``: that test
compares :func:`maneuver.integrators.coupled_maps` with scipy's ``expm`` of the same Van
Loan matrices without building a database. And ``WINDOW`` consecutive steps of each
(:func:`window`) in ``tests/data/coupled_windows.npz`` for ``tests/test_fast_step.py``,
which marches them with the interpolated step of :mod:`maneuver.coupled_step` and with the
exact one.

    .venv/bin/python tests/coupled_steps.py     # rewrites both files
    .venv/bin/python tests/coupled_steps.py --compare   # whole runs, interpolated vs exact

``--compare`` runs each slew whole twice, with the interpolated step and with the exact
exponential at every step, and prints max |diff| / peak of each point's elastic
displacement (the largest over the points): the figure docs/slews-and-sweeps.md quotes.

For each slew (``scenarios/*.toml`` with a [slew] the complete model runs, and the variants
of :mod:`unfold_sweep`), ``maneuver run``'s own coefficients D, K (n - 1, k, k), the forcing
p0, p1 (n - 1, k) and steps h (n - 1,), as :func:`maneuver.system_modes.integrate_system_modes`
hands them to ``coupled_maps`` (its first call: the run itself, not the grid estimate's
coarsened runs), of which :func:`select` keeps ``STEPS`` steps: half where the coupling
(the off-diagonal of K and all of D) is largest against the diagonal, half spread evenly
over the slew (holds and moves, the largest omega h among them).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "tests" / "data" / "coupled_steps.npz"
WINDOWS = ROOT / "tests" / "data" / "coupled_windows.npz"
#: Steps kept per slew.
STEPS = 32
#: Consecutive steps kept per slew for the interpolated step: 12 node spacings of
#: :data:`maneuver.coupled_step.NODE_SPACING`.
WINDOW = 96
FIELDS = ("D", "K", "p0", "p1", "h")


def select(D, K, p0, p1, h, steps: int = STEPS) -> dict:
    """``steps`` of a slew's steps (module docstring), as float32 (the test takes the
    rounded values as its coefficients, for both exponentials)."""
    k = D.shape[1]
    diag = np.abs(np.diagonal(K, axis1=1, axis2=2)).max(axis=1)
    off = np.abs(K - np.einsum("tk,kl->tkl", np.diagonal(K, axis1=1, axis2=2), np.eye(k)))
    coupling = (off.max(axis=(1, 2)) + np.abs(D).max(axis=(1, 2)) ** 2) / np.maximum(diag,
                                                                                      1e-300)
    strongest = np.argsort(coupling)[-(steps // 2):]
    spread = np.linspace(0, len(h) - 1, steps - len(strongest)).round().astype(int)
    fastest = np.argmax(np.sqrt(diag) * h)
    keep = np.unique(np.concatenate([strongest, spread, [fastest]]))
    return {f: np.asarray(x[keep], np.float32) for f, x in zip(FIELDS, (D, K, p0, p1, h))}


def window(D, K, p0, p1, h, steps: int = WINDOW) -> dict:
    """``steps`` consecutive steps of a slew centred on the step where the coupling is
    strongest (as :func:`select` measures it), as float32 like :func:`select` (rounding
    the coefficients blurs their smoothness at 6e-8 of each, well below the 1e-6 that the
    interpolated step's checks allow)."""
    k = D.shape[1]
    diag = np.abs(np.diagonal(K, axis1=1, axis2=2)).max(axis=1)
    off = np.abs(K - np.einsum("tk,kl->tkl", np.diagonal(K, axis1=1, axis2=2), np.eye(k)))
    coupling = (off.max(axis=(1, 2)) + np.abs(D).max(axis=(1, 2)) ** 2) / np.maximum(diag,
                                                                                      1e-300)
    first = int(np.clip(np.argmax(coupling) - steps // 2, 0, max(len(h) - steps, 0)))
    part = slice(first, first + steps)
    return {f: np.asarray(x[part], np.float32) for f, x in zip(FIELDS, (D, K, p0, p1, h))}


def capture(scenario: Path, db: Path) -> tuple[np.ndarray, ...] | None:
    """The coefficients ``coupled_maps`` receives on ``maneuver run`` of ``scenario`` (None
    if it runs the quasistatic model), its database built at ``db`` if missing."""
    import maneuver.system_modes as qs
    from maneuver.run import run_slew
    from maneuver.scenario import load_scenario
    from modal_db.build import build_database

    calls = []
    maps = qs.coupled_step_maps

    def record(*args):
        calls.append(tuple(np.array(x) for x in args))
        return maps(*args)
    if not db.exists():
        build_database(scenario, db, progress=False)
    qs.coupled_step_maps = record
    try:
        r = run_slew(load_scenario(scenario), "system-modes", str(db), fps=None)
    finally:
        qs.coupled_step_maps = maps
    if r.attrs.get("model") != "complete":
        return None
    first, total = [], 0
    for c in calls:  # the run's own blocks, up to its n - 1 steps
        first.append(c)
        total += len(c[4])
        if total >= len(r.t) - 1:
            break
    return tuple(np.concatenate([c[j] for c in first]) for j in range(5))


def jobs(folder: Path) -> list[Path]:
    """The shipped scenarios with a [slew] and the sweep's variants (written in folder)."""
    sys.path.insert(0, str(ROOT / "tests"))
    from unfold_sweep import CASES, DURATIONS, unfold_variant

    out = [p for p in sorted((ROOT / "scenarios").glob("*.toml"))
           if "\n[slew]" in p.read_text()]
    return out + [unfold_variant(folder, T, c) for c in CASES for T in DURATIONS]


def database(p: Path, folder: Path) -> Path:
    """Where the slew p's database is kept (the sweep's variants of one case share a
    structure, so a database)."""
    key = p.stem.split("_T")[0] if p.stem.startswith("unfold_case") else p.stem
    return folder / f"{key}.db.h5"


def compare(folder: Path) -> float:
    """Each slew run whole with the interpolated step and with the exact one (module
    docstring); prints one line a slew and returns the largest difference."""
    import maneuver.system_modes as qs
    from maneuver.integrators import coupled_maps
    from maneuver.run import run_slew
    from maneuver.scenario import load_scenario
    from modal_db.build import build_database

    step, worst = qs.coupled_step_maps, 0.0
    for p in jobs(folder):
        db = database(p, folder)
        if not db.exists():
            build_database(p, db, progress=False)
        runs = []
        for f in (step, coupled_maps):
            qs.coupled_step_maps = f
            try:
                runs.append(run_slew(load_scenario(p), "system-modes", str(db), fps=None,
                                     log=lambda m: None))
            finally:
                qs.coupled_step_maps = step
        if runs[0].attrs.get("model") != "complete":
            continue
        e = max(float(np.abs(np.asarray(runs[0].elastic[n]) - np.asarray(y)).max()
                      / np.abs(np.asarray(y)).max()) for n, y in runs[1].elastic.items())
        worst = max(worst, e)
        print(f"{p.stem}: {e:.2e} of the peak", flush=True)
    print(f"largest: {worst:.2e}")
    return worst


def main(folder: Path) -> dict:
    out, windows = {}, {}
    for p in jobs(folder):
        got = capture(p, database(p, folder))
        if got is not None:
            out.update({f"{p.stem}/{f}": x for f, x in select(*got).items()})
            windows.update({f"{p.stem}/{f}": x for f, x in window(*got).items()})
    np.savez_compressed(DATA, **out)
    np.savez_compressed(WINDOWS, **windows)
    return out


if __name__ == "__main__":
    import tempfile
    with tempfile.TemporaryDirectory() as d:
        compare(Path(d)) if "--compare" in sys.argv[1:] else main(Path(d))
