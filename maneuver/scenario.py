"""The whole scenario file as the slew simulation reads it: every section validated once.

:func:`modal_db.scenario.read_tables` validates the structure's sections and the database's
(``[loads]``, ``[database]``); this module validates the slew's from the same tables, in the
order they depend on each other: ``[slew]`` (the joints), the load profiles, ``[control]``
(the scripts are the feedback laws' references), ``[stresses]`` (the bodies' sections),
``[sweep]`` (the motion it stretches, or the driven joint whose gain it varies) and
``[study]``. Nothing downstream reads a table again.

A :class:`SlewScenario` is plain data like :class:`modal_db.specs.Scenario`, and is one: the
database builder and every ``modal_db`` function take it as they take the structure's
scenario. Its structure (:attr:`SlewScenario.structure`) is built on first use and kept, in
the manner of a Pinocchio model built once and used by every computation that follows; a
scenario changed with :func:`dataclasses.replace` is a new value and builds its own.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

from modal_db.fields import Reader
from modal_db.scenario import read_tables, read_toml
from modal_db.specs import Scenario
from modal_db.structure import build_structure

from .control import Control, parse_control
from .gain_sweep import has_gains, parse_gains
from .profiles import Profile, parse_profile
from .slew import Slew, parse_slew
from .stresses import StressSpec, parse_stresses
from .study import StudySpec, parse_study
from .sweep import parse_sweep


@dataclass(frozen=True)
class SlewScenario(Scenario):
    """A validated scenario file with its slew's sections.

    ``slew``, ``control``, ``sweep`` and ``study`` are None where the file has no such
    section (the commands that need one say so: :func:`maneuver.slew.slew_section`).
    ``profiles`` holds each ``[loads.<name>.profile]``, by load name; ``sweep`` is a
    :class:`maneuver.sweep.SweepSpec` (durations) or a :class:`maneuver.gain_sweep.GainSpec`
    (``[sweep.gains]``); ``inputs_hash`` digests the ``[slew]`` and ``[loads]`` tables as
    given (with the structure's hash it names what a result was computed from).
    """

    slew: Slew | None = None
    profiles: Mapping[str, Profile] = field(default_factory=dict)
    control: Control | None = None
    stresses: StressSpec = StressSpec(None, {})
    sweep: object = None
    study: StudySpec | None = None
    inputs_hash: str = ""

    @cached_property
    def structure(self):
        """The structure (:func:`modal_db.structure.build_structure`), built once."""
        return build_structure(self)


#: The slew's sections, in the order they are read (each may depend on the ones before).
SECTIONS = ("slew", "control", "stresses", "sweep", "study")


def load_scenario(path: str | Path, sections: tuple[str, ...] = SECTIONS) -> SlewScenario:
    """Read and validate a scenario file, every section (the file is read once).

    Parameters
    ----------
    path
        The scenario's TOML file; files it names (decks, matrices, URDFs) are found beside it.
    sections
        The slew's sections to read (:data:`SECTIONS`); the others are left as absent. A
        plant exported to design a controller from (``modal-db export``) reads ``[slew]``
        alone: ``[control]`` may name the controller file it is about to produce.

    Raises
    ------
    ScenarioError
        With the file, the field path and what was expected, for any malformed input.
    """
    return parse_scenario(read_toml(path), Path(path), sections)


def parse_scenario(data: Mapping, path: str | Path,
                   sections: tuple[str, ...] = SECTIONS) -> SlewScenario:
    """Validate the tables of a scenario read already, or built in code (a dict).

    Parameters
    ----------
    data
        The scenario's tables, as ``tomllib`` reads a file (dicts, lists, numbers, strings).
    path
        The file it stands for: named in every error, and the folder the files it names are
        found in (:func:`modal_db.scenario.parse_scenario`).
    sections
        The slew's sections to read (:func:`load_scenario`).
    """
    path = Path(path)
    base, data = read_tables(data, path)
    data = {k: v for k, v in data.items() if k not in SECTIONS or k in sections}
    rd = Reader(path)
    slew_t = data.get("slew")
    slew = parse_slew(rd, slew_t, base) if slew_t is not None else None
    profiles = {ld.name: parse_profile(rd, ld.profile, f"loads.{ld.name}.profile")
                for ld in base.loads}
    control = parse_control(rd, data.get("control"), base, slew)
    sweep_t = data.get("sweep")
    sweep = None
    if sweep_t is not None and slew is not None:  # without [slew], the sweep says so
        if has_gains(sweep_t):
            sweep = parse_gains(rd, sweep_t, base, slew, control, data.get("control"))
        else:
            sweep = parse_sweep(rd, sweep_t, base, slew, "model" in slew_t)
    study_t = data.get("study")
    fields = {f: getattr(base, f) for f in base.__dataclass_fields__}
    return SlewScenario(
        **fields, slew=slew, profiles=profiles, control=control,
        stresses=parse_stresses(rd, data.get("stresses"), base), sweep=sweep,
        study=parse_study(rd, study_t, base) if study_t is not None else None,
        inputs_hash=_inputs_hash(data))


def _inputs_hash(data: Mapping) -> str:
    """SHA-256 of the ``[slew]`` and ``[loads]`` tables as given (keys sorted)."""
    h = hashlib.sha256()
    for key in ("slew", "loads"):
        h.update(json.dumps(data.get(key, {}), sort_keys=True, default=str).encode())
    return h.hexdigest()
