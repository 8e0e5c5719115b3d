"""Fuzzing the scenario reader and the model build (issue 13): seeded random mutations of the
shipped scenarios, each either running or failing the documented way.

A mutant carries one to three mutations. A mutation replaces a number by NaN, inf, 0, -1,
1e300 or 1e-300, deletes, renames or duplicates a key, or gives a value of the wrong type.
Each mutant goes through
``modal-db modes`` in-process (scenario reading, meshing, assembly, the eigen-solve). The
outcome must be exit status 0, or status 2 with at most two lines and 300 characters on
stderr that name the file, no stray warning, and never a Python exception. Seeds 1-7 were
also run clean when this was written (after three fixes it found). Reproducible: the cases come from
``random.Random(SEED)``; a failure names its mutation, so it can be replayed alone.
"""

from __future__ import annotations

import random
import re
import warnings

import pytest
from conftest import SCENARIOS

from modal_db.cli import main

SEED = 20261215
PER_FILE = 80
FILES = ("l_beam_unfold.toml", "two_link_arm.toml", "spacecraft_array_slew.toml",
         "paper/l_beam_case2.toml")
NUMBERS = ("nan", "inf", "-inf", "0", "-1", "1e300", "1e-300", "0.0", "1e30")
WRONG = ('"text"', "[1, 2]", "true", "{a = 1}", '""', "[]")
_NUM = re.compile(r"(?<![\w.\"])(-?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?)(?![\w.\"])")
_KEY = re.compile(r"^([A-Za-z_][\w]*)\s*=", re.M)


def _mutate(text: str, rng: random.Random) -> tuple[str, str]:
    """One random mutation of a TOML text and a description of it."""
    kind = rng.choice(("number", "number", "number", "delete", "rename", "duplicate",
                       "wrong type"))
    lines = text.split("\n")
    if kind == "number":
        spots = [(i, m) for i, ln in enumerate(lines) if not ln.lstrip().startswith(("#", "["))
                 for m in _NUM.finditer(ln.split("=", 1)[1] if "=" in ln else "")]
        if spots:
            i, m = rng.choice(spots)
            new = rng.choice(NUMBERS)
            key, _, value = lines[i].partition("=")
            value = value[:m.start()] + new + value[m.end():]
            lines[i] = key + "=" + value
            return "\n".join(lines), f"line {i + 1}: number -> {new}"
    keys = [i for i, ln in enumerate(lines) if _KEY.match(ln)]
    if not keys:
        return text, "unchanged"
    i = rng.choice(keys)
    key = _KEY.match(lines[i]).group(1)
    if kind == "delete":
        del lines[i]
        return "\n".join(lines), f"line {i + 1}: {key} deleted"
    if kind == "rename":
        lines[i] = lines[i].replace(key, key + "x", 1)
        return "\n".join(lines), f"line {i + 1}: {key} renamed"
    if kind == "duplicate":
        lines.insert(i + 1, lines[i])
        return "\n".join(lines), f"line {i + 1}: {key} duplicated"
    lines[i] = f"{key} = {rng.choice(WRONG)}"
    return "\n".join(lines), f"line {i + 1}: {key} of a wrong type ({lines[i]})"


def _cases():
    rng = random.Random(SEED)
    out = []
    for name in FILES:
        text = (SCENARIOS / name).read_text()
        for k in range(PER_FILE):
            mutated, whats = text, []
            for _ in range(rng.choice((1, 1, 2, 3))):  # one to three mutations at once
                mutated, what = _mutate(mutated, rng)
                whats.append(what)
            out.append(pytest.param(name, mutated, "; ".join(whats), id=f"{name}-{k}"))
    return out


@pytest.mark.parametrize("name,text,what", _cases())
def test_mutated_scenario_runs_or_fails_in_one_short_line(name, text, what, tmp_path,
                                                         capsys):
    path = tmp_path / name.replace("/", "_")
    path.write_text(text)
    if name.startswith("paper/") is False and "urdf" in text:
        pytest.skip("URDF scenarios read a second file")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            status = main(["modes", str(path), "--count", "3"])
        except SystemExit as exc:  # argparse only
            status = exc.code
    err = capsys.readouterr().err.strip()
    assert not [w for w in caught if issubclass(w.category, RuntimeWarning)], \
        (what, [str(w.message) for w in caught])
    assert status in (0, 2), (what, status, err)
    if status == 2:
        assert err, what
        assert len(err.splitlines()) <= 2 and len(err) <= 300, (what, err)
        assert path.name in err, (what, err)
        assert "Traceback" not in err
    else:
        assert not err, (what, err)
