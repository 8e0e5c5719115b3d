"""One more slew in-process, two trees side by side: a commit's against the working tree.

    .venv/bin/python benchmarks/bench_slew_ab.py BEFORE_COMMIT [--rounds 5] [--repeat 3]

For the shipped unfold at 128 elements per beam (768 DOF) and the 3D arm at 16 elements per
link (192 DOF, ``[slew] model = "complete"``), as ``bench_peers.py`` makes them, the
databases built once: ``run_slew(scen, "system-modes", db)`` after one warm-up run, best of
``--repeat`` calls in a fresh process per tree, the two trees' processes interleaved for
``--rounds`` rounds (a burst of load hits both alike), best of all. Prints each round's
figures, the best of each tree, the largest difference of their outputs (elastic response
and joint reactions, relative to each output's peak) and the load average. The machine is
shared: the best of N is the least disturbed, and the figures move with the load.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
CASES = (("l_beam_unfold", 128), ("arm_3d_slew", 16))

ONE = r'''
import sys, time
tree, toml, db, n, out = sys.argv[1:6]
sys.path.insert(0, tree)
import numpy as np
import maneuver
from maneuver.run import run_slew
from maneuver.scenario import load_scenario
assert maneuver.__file__.startswith(tree), maneuver.__file__
scen = load_scenario(toml)
Q = dict(log=lambda m: None, fps=None)
r = run_slew(scen, "system-modes", db, **Q)
best = 1e9
for _ in range(int(n)):
    t0 = time.perf_counter()
    r = run_slew(scen, "system-modes", db, **Q)
    best = min(best, time.perf_counter() - t0)
arrays = {f"elastic_{k}": v for k, v in r.elastic.items()}
if r.reactions is not None:
    arrays.update({f"reaction_{k}": v for k, v in r.reactions.wrench.items()})
np.savez(out, **arrays)
print(best)
'''


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("before", help="the commit to compare the working tree with")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT / "benchmarks"))
    sys.path.insert(0, str(ROOT))
    from bench_peers import variant

    from modal_db.build import build_database

    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        before = folder / "before"
        before.mkdir()
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", args.before],
                                 check=True, capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(before)], input=archive, check=True)
        script = folder / "one.py"
        script.write_text(ONE)
        env = dict(os.environ)  # BLAS threads as bench_peers.py leaves them
        for name, n in CASES:
            toml = variant(folder, n, name)
            db = toml.with_suffix(".db.h5")
            build_database(toml, db, progress=False)
            best = {"before": [], "after": []}
            for _ in range(args.rounds):
                for tag, tree in (("before", before), ("after", ROOT)):
                    out = subprocess.run(
                        [sys.executable, str(script), str(tree), str(toml), str(db),
                         str(args.repeat), str(folder / f"{tag}.npz")],
                        check=True, capture_output=True, text=True, env=env)
                    best[tag].append(float(out.stdout.split()[-1]))
            a, b = np.load(folder / "before.npz"), np.load(folder / "after.npz")
            diff = max(float(np.abs(a[k] - b[k]).max() / max(np.abs(a[k]).max(), 1e-300))
                       for k in a.files)
            print(json.dumps({"case": f"{name} {n}", "rounds_ms": {
                t: [round(x * 1e3, 1) for x in v] for t, v in best.items()},
                "best_before_ms": round(min(best["before"]) * 1e3, 1),
                "best_after_ms": round(min(best["after"]) * 1e3, 1),
                "max_rel_diff": diff}))
    print("load average", " ".join(f"{x:.2f}" for x in os.getloadavg()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
