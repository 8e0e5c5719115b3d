"""Mode tables for people: computed frequencies beside labels and reference values.

Used by the command line (``modal-db modes``, ``modal-db reference``) and by docs/paper.md's
table of the paper's values. Computation lives elsewhere; this module only runs it and lays
the numbers out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .assembly import assemble
from .classify import label_full_shapes, label_modes
from .components import component_modes
from .modes import system_modes
from .scenario import ReferenceSet, Scenario
from .structure import Structure, build_structure


@dataclass(frozen=True)
class ModeRow:
    index: int
    frequency_hz: float
    where: str
    kind: str
    reference_hz: float | None

    @property
    def deviation_pct(self) -> float | None:
        if self.reference_hz is None:
            return None
        return 100.0 * (self.frequency_hz / self.reference_hz - 1.0)


@dataclass(frozen=True)
class ModeTable:
    """One set of modes (system, or one component) with its context."""

    title: str
    q_deg: dict
    n_dofs: int
    rigid_modes: int
    rows: tuple[ModeRow, ...]
    reference: ReferenceSet | None
    effective_mass: np.ndarray | None  # (k, 6) for system modes

    @property
    def frequencies_hz(self) -> list[float]:
        return [r.frequency_hz for r in self.rows]

    def to_json(self) -> dict:
        out = {
            "title": self.title,
            "at_deg": self.q_deg,
            "dofs": self.n_dofs,
            "rigid_body_modes": self.rigid_modes,
            "frequencies_hz": self.frequencies_hz,
            "modes": [{"mode": r.index, "frequency_hz": r.frequency_hz, "body": r.where,
                       "motion": r.kind, "reference_hz": r.reference_hz,
                       "deviation_pct": r.deviation_pct} for r in self.rows],
            "reference_source": self.reference.source if self.reference else None,
        }
        if self.effective_mass is not None:
            out["effective_mass"] = {
                "directions": ["x (kg)", "y (kg)", "z (kg)", "rx (kg m^2)", "ry (kg m^2)",
                               "rz (kg m^2)"],
                "per_mode": self.effective_mass.tolist()}
        return out

    def to_text(self) -> str:
        lines = [self.title]
        ref = self.reference is not None
        head = f"{'mode':>4}  {'freq [Hz]':>11}  {'body':<10} {'motion':<24}"
        if ref:
            head += f" {'ref [Hz]':>9} {'dev':>7}"
        lines.append(head)
        for r in self.rows:
            line = f"{r.index:>4}  {r.frequency_hz:>11.4f}  {r.where:<10} {r.kind:<24}"
            if ref:
                line += (f" {r.reference_hz:>9.2f} {r.deviation_pct:>+6.1f}%"
                         if r.reference_hz is not None else f" {'-':>9} {'':>7}")
            lines.append(line)
        if ref:
            lines.append(f"reference: {self.reference.source}")
        return "\n".join(lines)


def _rows(freqs: np.ndarray, labels, reference: ReferenceSet | None) -> tuple[ModeRow, ...]:
    ref = list(reference.frequencies_hz) if reference else []
    return tuple(ModeRow(i + 1, float(f), lab.where, lab.kind,
                         ref[i] if i < len(ref) else None)
                 for i, (f, lab) in enumerate(zip(freqs, labels)))


def _qdeg(scen: Scenario, q: np.ndarray) -> dict:
    return {j.name: float(np.degrees(a)) for j, a in zip(scen.movable, q)}


def _at(scen: Scenario, q: np.ndarray) -> str:
    d = _qdeg(scen, q)
    return ", ".join(f"{k}={v:g} deg" for k, v in d.items()) or "fixed geometry"


def _reference_applies(scen: Scenario, q: np.ndarray) -> bool:
    # A scenario's reference values belong to the configuration written in the file.
    return bool(np.allclose(q, scen.q0, rtol=0.0, atol=1e-12))


def system_table(structure: Structure, q: np.ndarray, count: int) -> ModeTable:
    """System modes at q with labels, beside the scenario's reference if it has one and q is
    the file's configuration."""
    scen = structure.scenario
    ref = scen.reference_system if _reference_applies(scen, q) else None
    asm = assemble(structure, q)
    ms = system_modes(asm, count)
    labels = label_modes(structure, asm, ms.shapes)
    kind = "planar" if scen.planar else "3D"
    title = (f"{scen.name}: system modes at {_at(scen, q)} ({asm.n} DOF, {kind}, "
             f"{scen.base} base)")
    return ModeTable(title, _qdeg(scen, q), asm.n, ms.rigid_shapes.shape[1],
                     _rows(ms.frequencies_hz, labels, ref), ref, ms.effective_mass)


def component_table(structure: Structure, q: np.ndarray, body: str, count: int | None = None
                    ) -> ModeTable:
    """Component modes of ``body`` with the interface the scenario gives it."""
    scen = structure.scenario
    spec = scen.component(body)
    count = count or spec.count
    asm = assemble(structure, q)
    cm = component_modes(structure, asm, body, spec.interface, count)
    # Label with the same machinery: embed the component shapes in the full DOF space.
    full = np.zeros((structure.n_full_dofs, cm.shapes.shape[1]))
    full[cm.dofs] = cm.shapes
    labels = label_full_shapes(structure, asm, full)
    ref = scen.reference_components.get(body) if _reference_applies(scen, q) else None
    title = (f"{scen.name}: component modes of {body} ({spec.interface}) at {_at(scen, q)}, "
             f"{len(cm.dofs)} DOF")
    return ModeTable(title, _qdeg(scen, q), len(cm.dofs), cm.rigid_shapes.shape[1],
                     _rows(cm.frequencies_hz, labels, ref), ref, None)


def reference_tables(paths) -> list[tuple[Scenario, list[ModeTable]]]:
    """For each scenario: its system table and one table per component with a reference."""
    from .scenario import load_scenario

    out = []
    for p in paths:
        scen = load_scenario(p)
        st = build_structure(scen)
        tables = [system_table(st, scen.q0, scen.mode_count)]
        for body in scen.reference_components:
            tables.append(component_table(st, scen.q0, body))
        out.append((scen, tables))
    return out


def side_by_side(results, markdown: bool = False) -> str:
    """Tables grouped by kind (system, each component), scenarios as columns, then a summary
    counting distinct reference entries (an entry repeated across scenarios with the same
    computed value counts once)."""
    groups: dict[str, list[tuple[Scenario, ModeTable]]] = {}
    for scen, tables in results:
        for t in tables:
            key = "system modes" if "system modes" in t.title else t.title.split(": ")[1].split(
                " at ")[0]
            groups.setdefault(key, []).append((scen, t))
    out = []
    distinct: dict[tuple, float] = {}
    for key, items in groups.items():
        names = [s.name for s, _ in items]
        nrow = max(len(t.rows) for _, t in items)
        if markdown:
            sources = list(dict.fromkeys(t.reference.source for _, t in items if t.reference))
            out.append(f"**{key}** (reference: {'; '.join(sources) or 'none'})\n")
            out.append("| mode | " + " | ".join(f"{n}: ours | ref | dev" for n in names) + " |")
            out.append("|---|" + "---|---|---|" * len(names))
        else:
            out.append(f"== {key}")
            out.append(f"{'mode':>4} " + " ".join(f"{n[:27]:>29}" for n in names))
            out.append(f"{'':>4} " + " ".join(f"{'ours':>9} {'ref':>9} {'dev':>9}"
                                               for _ in names))
        for i in range(nrow):
            cells = []
            for _, t in items:
                if i >= len(t.rows) or t.rows[i].reference_hz is None:
                    cells.append(("-", "-", "-"))
                    continue
                r = t.rows[i]
                cells.append((f"{r.frequency_hz:.3f}", f"{r.reference_hz:.2f}",
                              f"{r.deviation_pct:+.1f}%"))
                distinct[(key, i, r.reference_hz, round(r.frequency_hz, 9))] = r.deviation_pct
            if markdown:
                out.append(f"| f{i + 1} | " + " | ".join(" | ".join(c) for c in cells) + " |")
            else:
                out.append(f"{'f' + str(i + 1):>4} " + " ".join(
                    f"{a:>9} {b:>9} {c:>9}" for a, b, c in cells))
        out.append("")
    devs = np.abs(np.array(list(distinct.values())))
    if len(devs):
        out.append(f"{len(devs)} distinct reference entries: {int(np.sum(devs <= 2.0))} within "
                   f"2 %, {int(np.sum(devs <= 7.0))} within 7 %, largest deviation "
                   f"{devs.max():.1f} %")
    return "\n".join(out)
