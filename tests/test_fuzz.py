"""Fuzzing the scenario reader and the model build (issue 13): seeded random mutations of the
shipped scenarios, each either running or failing the documented way.

A mutant carries one to three mutations. A mutation replaces a number by NaN, inf, 0, -1,
1e300 or 1e-300, deletes, renames or duplicates a key, or gives a value of the wrong type.
Each mutant goes through
``modal-db modes`` in-process (scenario reading, meshing, assembly, the eigen-solve). The
outcome must be exit status 0, or status 2 with at most two lines and 300 characters on
stderr that name the file, no stray warning, and never a Python exception. Seeds 1-7 were
also run clean when this was written (after three fixes it found). A second set mutates the
``[slew]`` tables of two shipped slews and goes through ``maneuver run`` on the shipped
database (it found a move of 1e300 s overflowing a Python float: a traceback).
Reproducible: the cases come from ``random.Random(SEED)``; a failure names its mutation, so
it can be replayed alone.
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


def _quiet_status(main_fn, argv, what) -> int:
    """Exit status of a command run in-process, asserting it raised no RuntimeWarning."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            status = main_fn(argv)
        except SystemExit as exc:  # argparse only
            status = exc.code
    assert not [w for w in caught if issubclass(w.category, RuntimeWarning)], \
        (what, [str(w.message) for w in caught])
    return status


@pytest.mark.parametrize("name,text,what", _cases())
def test_mutated_scenario_runs_or_fails_in_one_short_line(name, text, what, tmp_path,
                                                         capsys):
    path = tmp_path / name.replace("/", "_")
    path.write_text(text)
    if name.startswith("paper/") is False and "urdf" in text:
        pytest.skip("URDF scenarios read a second file")
    status = _quiet_status(main, ["modes", str(path), "--count", "3"], what)
    err = capsys.readouterr().err.strip()
    assert status in (0, 2), (what, status, err)
    if status == 2:
        assert err, what
        assert len(err.splitlines()) <= 2 and len(err) <= 300, (what, err)
        assert path.name in err, (what, err)
        assert "Traceback" not in err
    else:
        assert not err, (what, err)


# -- maneuver run: the [slew] tables ----------------------------------------------------------

RUN_FILES = ("two_link_arm.toml", "l_beam_unfold.toml")
RUN_PER_FILE = 100


def _run_cases():
    """Mutants of the [slew] tables only (everything from the ``[slew]`` line on), so that
    the shipped database of the structure is reused and a case costs one slew."""
    rng = random.Random(SEED + 1)
    out = []
    for name in RUN_FILES:
        text = (SCENARIOS / name).read_text()
        cut = text.index("\n[slew]")
        for k in range(RUN_PER_FILE):
            tail, whats = text[cut:], []
            for _ in range(rng.choice((1, 1, 2))):
                tail, what = _mutate(tail, rng)
                whats.append(what)
            out.append(pytest.param(name, text[:cut] + tail, "; ".join(whats),
                                    id=f"run-{name}-{k}"))
    return out


@pytest.fixture(scope="module")
def run_databases(tmp_path_factory):
    """The two structures' databases, built once (the .db.h5 beside a shipped scenario is a
    local cache, not in the repository)."""
    d = tmp_path_factory.mktemp("fuzz_db")
    out = {}
    for name in RUN_FILES:
        (d / name).write_text((SCENARIOS / name).read_text())
        assert main(["build", str(d / name), "-q"]) == 0
        out[name] = d / name.replace(".toml", ".db.h5")
    return out


@pytest.mark.parametrize("name,text,what", _run_cases())
def test_mutated_slew_runs_or_fails_in_one_short_line(name, text, what, tmp_path, capsys,
                                                     run_databases):
    import shutil

    from maneuver.cli import main as maneuver

    path = tmp_path / name
    path.write_text(text)
    shutil.copy(run_databases[name], tmp_path / name.replace(".toml", ".db.h5"))
    out = tmp_path / "out" / "r.h5"
    status = _quiet_status(maneuver, ["run", str(path), "-o", str(out), "--fps", "0"], what)
    err = capsys.readouterr().err.strip()
    assert status in (0, 2), (what, status, err)
    if status == 2:
        # At most the progress line (the database reused) and the message, each short.
        lines = err.splitlines()
        assert len(lines) <= 2 and all(len(x) <= 300 for x in lines), (what, err)
        assert path.name in lines[-1] and "Traceback" not in err, (what, err)
        assert not out.exists() and not (out.parent / "r.h5.partial").exists(), what
    else:
        assert out.exists(), what
