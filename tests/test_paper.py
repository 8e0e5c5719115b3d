"""The reference paper's Tables 2, 3 and 4 (tests/data/l_beam_paper.toml, a copy of the
project's clean transcription of the scan).

The paper prints two decimals read off a scan, so a value like 0.07 Hz carries a rounding
uncertainty of +-7 %; the issue's bounds are at least 36 of the 42 distinct entries within 2 %
and none beyond 7 %. Table 3 is identical in the three cases (E1 does not change), so its six
entries count once: 18 + 6 + 18 = 42.
"""

from __future__ import annotations

import tomllib

import numpy as np
from conftest import ROOT, SCENARIOS

from maneuver.scenario import load_scenario
from modal_db.report import component_table, reference_tables, side_by_side, system_table
from modal_db.structure import build_structure

REF = ROOT / "tests" / "data" / "l_beam_paper.toml"
CASES = [SCENARIOS / "paper" / f"l_beam_case{c}.toml" for c in (1, 2, 3)]


def test_scenarios_carry_the_paper_values_and_parameters():
    # The deviations below are computed against the scenarios' [reference] tables: check that
    # those, and the structural parameters, are the transcription's.
    ref = tomllib.loads(REF.read_text())
    for c, path in enumerate(CASES, start=1):
        s = load_scenario(path)
        assert list(s.reference_system.frequencies_hz) == ref["table2_system_modes_hz"][f"case{c}"]
        assert list(s.reference_components["B1"].frequencies_hz) == \
            ref["table3_b1_cantilever_tip_mass_hz"][f"case{c}"]
        assert list(s.reference_components["B2"].frequencies_hz) == \
            ref["table4_b2_cantilever_hz"][f"case{c}"]
        g = ref["geometry"]
        for body, n in (("B1", "1"), ("B2", "2")):
            b = s.body(body)
            assert b.length == g["L" + n] and b.section.A == g["A" + n]
            assert b.section.Iz == g["I" + n] and b.section.rho == g["rho" + n]
            assert b.section.E == ref["cases"][str(c)]["E" + n]
        assert s.planar and s.base == "clamped"
        assert np.degrees(s.q0[0]) == 90.0


def _distinct_deviations():
    devs = []
    for c, path in enumerate(CASES, start=1):
        s = load_scenario(path)
        st = build_structure(s)
        sys_t = system_table(st, s.q0, 6)
        devs += [r.deviation_pct for r in sys_t.rows]
        b2 = component_table(st, s.q0, "B2")
        devs += [r.deviation_pct for r in b2.rows]
        b1 = component_table(st, s.q0, "B1")
        if c == 1:
            devs += [r.deviation_pct for r in b1.rows]
            b1_case1 = b1.frequencies_hz
        else:  # same E1, same outboard mass: Table 3 is one table
            assert np.allclose(b1.frequencies_hz, b1_case1, rtol=1e-12)
    return np.abs(np.array(devs))


def test_tables_2_3_4_within_the_issue_bounds():
    d = _distinct_deviations()
    assert d.size == 42
    assert np.sum(d <= 2.0) >= 36, np.round(d, 2)
    assert d.max() <= 7.0, np.round(d, 2)


def test_side_by_side_report_counts_the_same_entries():
    text = side_by_side(reference_tables(CASES))
    d = _distinct_deviations()
    assert (f"42 distinct reference entries: {int(np.sum(d <= 2.0))} within 2 %, "
            f"{int(np.sum(d <= 7.0))} within 7 %") in text


def test_modelling_choice_matters():
    # Evidence for the documented choice: without rotary inertia (Euler-Bernoulli) the same mesh
    # misses the bounds (B2's second bending is 3.7 % high), so the test above can fail.
    import copy
    from pathlib import Path

    from maneuver.scenario import parse_scenario
    data = tomllib.loads(CASES[2].read_text())
    for b in ("B1", "B2"):
        data["bodies"][b]["theory"] = "euler-bernoulli"
    s = parse_scenario(copy.deepcopy(data), Path(CASES[2]))
    st = build_structure(s)
    dev = [abs(r.deviation_pct) for r in component_table(st, s.q0, "B2").rows]
    assert dev[1] > 3.0
