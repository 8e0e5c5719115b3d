"""The unfold rate sweep: the shipped L-beam unfold (cycloidal, 90 -> 0 deg) with other move
durations and the paper's case-2 or case-3 stiffness. Shared by the tests and by
``benchmarks/bench_reference.py`` so that both run the same cases.

Case 2 is the shipped file (E2 = 2e5 Pa); case 3 has E2 = 2e7 Pa like the paper's
``l_beam_case3.toml``. Each slew is the move followed by ``FREE`` s of free vibration.
"""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
UNFOLD = ROOT / "scenarios" / "l_beam_unfold.toml"
DURATIONS = (40.0, 20.0, 10.0, 5.0, 2.5)
CASES = (2, 3)
FREE = 10.0
E2 = {2: "2.0e5", 3: "2.0e7"}
#: The engine's mesh for the sweep: 8 elements per FE element of ours. Its default, 2, is
#: not converged on these fast slews: at case 3, T = 2.5 s it is 0.70 % of the peak from a
#: run with 16, where 8 is within 0.04 % (tests/test_exudyn.py,
#: test_sweep_engine_mesh_is_converged).
SWEEP_ENGINE = {"split": 8}


def _sub(pattern: str, repl: str, text: str) -> str:
    out, n = re.subn(pattern, repl, text, count=1, flags=re.M)
    if n != 1:
        raise ValueError(f"{UNFOLD}: no line matching {pattern!r}")
    return out


def unfold_variant(folder: Path, T: float, case: int) -> Path:
    """Write the unfold with a move of T s and the case's stiffness; return its path. The
    structure (and so the database) depends only on the case."""
    text = UNFOLD.read_text()
    text = _sub(r"^youngs_modulus = 2\.0e5$", f"youngs_modulus = {E2[case]}", text)
    text = _sub(r"^duration = 25\.7$", f"duration = {T!r}", text)
    text = _sub(r"^\[slew\]\nduration = 40\.0$", f"[slew]\nduration = {T + FREE!r}", text)
    if case != 2:
        text = text.replace("case 2", f"case {case}")
    path = Path(folder) / f"unfold_case{case}_T{T:g}.toml"
    path.write_text(text)
    return path


def rate_ratio(T: float, first_frequency_hz: float) -> float:
    """Peak rate of the cycloidal 90 deg move (pi / T rad/s) over the first frequency."""
    import math
    return (math.pi / T) / (2 * math.pi * first_frequency_hz)
