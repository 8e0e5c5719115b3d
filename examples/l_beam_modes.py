"""The paper's L-beam, case 2: its six system modes beside the paper's Table 2.

    .venv/bin/python examples/l_beam_modes.py

``FREQUENCIES`` (Hz, ours) and ``PAPER`` (Hz, Table 2 as printed) are computed on import, so
that tests/test_examples.py can hold the figure: every mode within 2.5 % of the paper's two
decimals (read from a scanned copy).
"""

from pathlib import Path

import numpy as np

from modal_db import assemble, build_structure, load_scenario, system_modes

ROOT = Path(__file__).resolve().parents[1]

scen = load_scenario(ROOT / "scenarios" / "paper" / "l_beam_case2.toml")
asm = assemble(build_structure(scen), scen.q0)  # the file's configuration: the L at 90 deg
FREQUENCIES = system_modes(asm, 6).omega / (2 * np.pi)
PAPER = np.array([0.67, 2.82, 4.18, 10.22, 11.20, 19.93])  # Table 2, case 2

if __name__ == "__main__":
    for i, (f, ref) in enumerate(zip(FREQUENCIES, PAPER), 1):
        print(f"mode {i}: {f:8.4f} Hz   paper {ref:6.2f} Hz   {100 * (f / ref - 1):+.1f} %")
