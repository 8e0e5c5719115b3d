"""Pathological scenario files (issue 13): nesting deeper than the TOML parser recurses, keys
and values of megabytes, arrays of millions of items. Each gives one line of at most 300
characters naming the file, exit status 2, no traceback, and nothing left behind, for both
``modal-db modes`` and ``maneuver run``.

The big cases are 5 MB rather than the issue's 50 MB: the code paths are the same (every
part of a message is cut, not only the value), and a 50 MB file would cost the suite seconds
per case in the TOML parser alone.
"""

from __future__ import annotations

import pytest

from maneuver.cli import main as maneuver
from modal_db.cli import main as modal_db

HEAD = '[base]\ntype = "clamped"\nplanar = true\n'
BIG = 5_000_000

CASES = {  # id: (file text, text the message must contain)
    "nested arrays": (HEAD + "[analysis]\nx = " + "[" * 5000 + "]" * 5000 + "\n", "nested"),
    "nested inline tables": (HEAD + "[analysis]\nx = " + "{a=" * 5000 + "1" + "}" * 5000
                             + "\n", "nested"),
    "deep array at a field": (HEAD + "[analysis]\nmodes = " + "[" * 400 + "1" + "]" * 400
                              + "\n", "analysis.modes"),
    "deep inline table at a field": (HEAD + "[analysis]\nmodes = " + "{a=" * 300 + "1"
                                     + "}" * 300 + "\n", "analysis.modes"),
    "dotted key 3000 deep": (HEAD + "a." * 3000 + "b = 1\n", "base.a"),
    "huge key": (HEAD + "k" * BIG + " = 1\n", "base.kkk"),
    "huge table name": (HEAD + "[bodies." + "k" * BIG + ']\ntype = "rigid"\nmass = 1.0\n'
                        "inertia = [1.0, 1.0, 1.0]\n", "bodies.kkk"),
    "huge string value": (HEAD.replace("true", '"' + "x" * BIG + '"'), "base.planar"),
    "array of millions": (HEAD + "[analysis]\nmodes = [" + ",".join(["1"] * 2_000_000)
                          + "]\n", "analysis.modes"),
    "huge number": (HEAD + "[analysis]\nmodes = 1" + "0" * 5000 + "\n", "4,300 digits"),
    "huge float": (HEAD + "[analysis]\nmodes = 1" + "0" * 5000 + ".5\n", "analysis.modes"),
    "not utf-8": (None, "UTF-8"),
    "binary": (b"\x00\x01\x02" * 1000, "TOML"),
}


@pytest.mark.parametrize("command", ["modes", "run"])
@pytest.mark.parametrize("name", list(CASES))
def test_pathological_file_is_one_line(tmp_path, capfd, name, command):
    text, want = CASES[name]
    path = tmp_path / "weird.toml"
    if text is None:
        path.write_bytes(b'[base]\ntype = "cl\xe9mped"\n')
    elif isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    before = sorted(p.name for p in tmp_path.iterdir())
    if command == "modes":
        status = modal_db(["modes", str(path)])
    else:
        status = maneuver(["run", str(path), "-o", str(tmp_path / "r.h5")])
    _, err = capfd.readouterr()
    lines = err.strip().splitlines()
    assert status == 2, err[:500]
    assert len(lines) == 1 and len(lines[0]) <= 300, err[:500]
    assert "weird.toml" in err and want in err and "Traceback" not in err, err[:500]
    assert sorted(p.name for p in tmp_path.iterdir()) == before
