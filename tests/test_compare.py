"""``maneuver compare`` compares only what can be compared.

The reference is interpolated at the samples of the results judged, so its time span must
cover theirs: otherwise the interpolation holds the reference's end values and the printed
difference means nothing (two runs of different durations used to report 0.000 %). Two
results with no output point and no joint in common have nothing to compare (they used to
exit 0). Each such pair is refused in one line naming both files and the spans or names,
exit 2; a comparable pair says what it compared.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from maneuver.cli import main as maneuver
from maneuver.results import SlewResults, compare_results, read_results, write_results
from modal_db.errors import ModalDbError


def _write(path, t, points=("tip",), joints=("elbow",)):
    """A small results file: each point moves as sin(2 pi t) along x, each joint's torque
    is 10 sin(2 pi t)."""
    nt, nq = len(t), len(joints)
    z = np.zeros((nt, nq))
    u = np.column_stack([np.sin(2 * np.pi * t), 0 * t, 0 * t])
    tau = np.tile(10 * np.sin(2 * np.pi * t)[:, None], (1, nq))
    write_results(path, SlewResults(
        t=t, joints=tuple(joints), q=z, qd=z, qdd=z, eta=np.zeros((nt, 0)),
        elastic={p: u for p in points}, total={p: u for p in points}, torque=tau,
        torque_rigid=0 * tau, monitor={}, switches=np.zeros((0, 5)),
        attrs={"method": "system-modes"}))
    return path


REFUSED = {  # id: (results' times and names, reference's), words the message must hold
    "reference shorter": ((np.linspace(0, 2, 41), {}), (np.linspace(0, 1, 21), {}),
                          ["t = 0 to 2 s", "t = 0 to 1 s"]),
    "reference starts later": ((np.linspace(0, 2, 41), {}), (np.linspace(0.5, 2, 31), {}),
                               ["t = 0 to 2 s", "t = 0.5 to 2 s"]),
    "spans disjoint": ((np.linspace(0, 1, 11), {}), (np.linspace(2, 3, 11), {}),
                       ["t = 0 to 1 s", "t = 2 to 3 s"]),
    "reference one sample": ((np.linspace(0, 1, 11), {}), (np.array([0.0]), {}),
                             ["t = 0 to 1 s", "t = 0 to 0 s"]),
    "no point or joint in common": (
        (np.linspace(0, 1, 11), {"points": ("tip",), "joints": ("elbow",)}),
        (np.linspace(0, 1, 11), {"points": ("mast",), "joints": ("shoulder",)}),
        ["in common", "'tip'", "'mast'", "'elbow'", "'shoulder'"]),
    "no points at all, joints differ": (
        (np.linspace(0, 1, 11), {"points": ()}),
        (np.linspace(0, 1, 11), {"points": (), "joints": ("wrist",)}),
        ["in common", "'elbow'", "'wrist'"]),
}


@pytest.mark.parametrize("name", list(REFUSED))
def test_incomparable_pairs_are_refused(tmp_path, capsys, monkeypatch, name):
    # The files named as a user in their folder would: the message is cut at 290 characters
    # (modal_db.cli), and two long temporary paths (pytest-xdist adds a folder per worker)
    # left the last names past the cut.
    monkeypatch.chdir(tmp_path)
    (t, kw), (t_ref, kw_ref), words = REFUSED[name]
    a = _write(Path("a.h5"), t, **kw)
    b = _write(Path("b.h5"), t_ref, **kw_ref)
    assert maneuver(["compare", str(a), str(b)]) == 2
    cap = capsys.readouterr()
    err = cap.err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert str(a) in err and str(b) in err, err
    for w in words:
        assert w in err, (w, err)
    assert "%" not in cap.out  # no difference printed before the refusal
    with pytest.raises(ModalDbError):  # the library call refuses the same pair
        compare_results(read_results(a), read_results(b))


def test_a_reference_covering_a_shorter_run_is_compared_over_its_span(tmp_path, capsys):
    # The same motion on both: the results' samples [0, 1] s lie inside the reference's
    # [0, 2] s; the reference's 1 ms samples interpolate sin(2 pi t) to (2 pi h)^2 / 8 = 5e-6
    # of its peak, far below the 0.001 % printed.
    a = _write(tmp_path / "a.h5", np.linspace(0, 1, 21))
    b = _write(tmp_path / "b.h5", np.linspace(0, 2, 2001))
    assert maneuver(["compare", str(a), str(b)]) == 0
    out = capsys.readouterr().out
    assert "compared: t = 0 to 1 s (21 samples" in out, out
    assert "points: tip; joints: elbow" in out, out
    assert "tip: elastic displacement 0.000 %" in out, out


def test_only_the_common_names_are_compared_and_said(tmp_path, capsys):
    t = np.linspace(0, 1, 11)
    a = _write(tmp_path / "a.h5", t, points=("tip", "mid"), joints=("elbow", "wrist"))
    b = _write(tmp_path / "b.h5", t, points=("tip", "root"), joints=("wrist",))
    assert maneuver(["compare", str(a), str(b)]) == 0
    out = capsys.readouterr().out
    assert "points: tip; joints: wrist" in out, out
    assert "mid:" not in out and "root:" not in out and "elbow:" not in out, out
    c = compare_results(read_results(a), read_results(b))
    assert list(c["points"]) == ["tip"] and list(c["torques"]) == ["wrist"]
    assert c["span"] == (0.0, 1.0)


def test_endpoints_differing_by_rounding_still_compare(tmp_path):
    # A grid built by accumulating steps ends a few ulps from one built by linspace; the
    # 1e-9-of-the-span slack of compare_results accepts that (and nothing a sample long).
    t = np.cumsum(np.full(10, 0.1)) - 0.1  # ends at 0.9000000000000001
    a = _write(tmp_path / "a.h5", t)
    b = _write(tmp_path / "b.h5", np.linspace(0, 0.9, 10))
    assert t[-1] != 0.9
    c = compare_results(read_results(a), read_results(b))
    assert c["points"]["tip"][0] < 1e-12  # the same motion, sampled at the same times
