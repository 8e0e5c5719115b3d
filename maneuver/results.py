"""The results of a slew: one HDF5 file (layout in docs/results-format.md), CSV and PNG plots.

This module owns the results layout and nothing else: it writes what a run computed and reads
it back for ``maneuver view`` and for tests. Every file is made in memory and written through
:mod:`modal_db.outputs`: under a temporary name, its room reserved, renamed when complete (with
the other files of its set, if the caller gives one), so that a full disk is one line
(:class:`~modal_db.errors.StorageError`) and leaves the previous outputs as they were.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from modal_db.outputs import OutputSet, within
from modal_db.section_forces import NASTRAN_COMPONENTS, nastran_element_forces

from .joint_reactions import JointReactions
from .section_loads import BodySections, envelope

RESULTS_SCHEMA = 1
#: The components of a joint reaction (``/outputs/joints/<joint>/reaction``).
REACTION_COMPONENTS = "Fx Fy Fz Mx My Mz"


@dataclass(frozen=True)
class SlewResults:
    """Everything a run writes. Arrays on the time grid t (nt,).

    q, qd, qdd : (nt, nq) rad, rad/s, rad/s^2;  eta : (nt, k) (k = 0 for full-order methods)
    elastic, total : point -> (nt, 3) m, base frame
    torque, torque_rigid : (nt, nq) N m
    monitor : name -> (nt,);  switches : (s, 5) rows (t, from, to, energy lost J, fraction)
    attrs : file attributes (scenario and database hashes, method, version, warnings ...)
    frames : the viewer's decimated frames of the deforming structure, or None
    sections : body -> :class:`maneuver.section_loads.BodySections` (system modes on a
        database with section forces; empty otherwise)
    reactions : :class:`maneuver.joint_reactions.JointReactions`, every joint's six-
        component reaction in its joint frame, or None
    """

    t: np.ndarray
    joints: tuple[str, ...]
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    eta: np.ndarray
    elastic: dict
    total: dict
    torque: np.ndarray
    torque_rigid: np.ndarray
    monitor: dict
    switches: np.ndarray
    attrs: dict = field(default_factory=dict)
    frames: object = None  # maneuver.viewer.frames.Frames, written to /viewer
    slew: object = None  # the maneuver.slew.Slew run (not written: the scenario holds it)
    sections: dict = field(default_factory=dict)
    reactions: JointReactions | None = None
    control: dict = field(default_factory=dict)  # torque-driven joints: joint -> {name: (nt,)}


def write_results(path: Path, r: SlewResults, outputs: OutputSet | None = None) -> None:
    """Write the results file ``path``, as part of ``outputs`` (or alone): an existing file is
    replaced only by a complete one, and never a half file under the final name."""
    image = io.BytesIO()  # made in memory: HDF5 never meets the disk's failures
    with h5py.File(image, "w") as f:
        f.attrs["schema_version"] = RESULTS_SCHEMA
        for k, v in r.attrs.items():
            f.attrs[k] = v
        f.create_dataset("t", data=r.t, dtype="f8")
        f.create_dataset("joints", data=np.array(r.joints, dtype=object),
                         dtype=h5py.string_dtype())
        for name in ("q", "qd", "qdd", "eta"):
            f.create_dataset(name, data=getattr(r, name), dtype="f8")
        f.create_dataset("joint_torque", data=r.torque, dtype="f8")
        f.create_dataset("joint_torque_rigid", data=r.torque_rigid, dtype="f8")
        out = f.create_group("outputs")
        for p in r.elastic:
            g = out.create_group(p)
            g.create_dataset("elastic_displacement", data=r.elastic[p], dtype="f8")
            g.create_dataset("total_position", data=r.total[p], dtype="f8")
        for body, s in r.sections.items():
            _write_sections(out.require_group(body), s)
        if r.reactions is not None and r.reactions.wrench:
            _write_reactions(out.require_group("joints"), r.reactions)
        if r.control:
            ctl = f.create_group("control")
            for joint, series in r.control.items():
                g = ctl.require_group(joint) if joint else ctl
                for k, v in series.items():
                    g.create_dataset(k, data=v, dtype="f8")
        mon = f.create_group("monitor")
        for k, v in r.monitor.items():
            mon.create_dataset(k, data=v)
        mon.create_dataset("switches", data=np.asarray(r.switches, float).reshape(-1, 5),
                           dtype="f8")
        if r.frames is not None:
            from .viewer.frames import write_frames
            write_frames(f.create_group("viewer"), r.frames)
        f.visititems(_label_units)
    with within(outputs) as outs:
        outs.write(path, image.getvalue())


#: Each results dataset's unit by its name (docs/results-format.md's table), where its
#: writer did not set one; "-" a fraction, ratio, index or name.
UNITS = {"t": "s", "q": "rad", "qd": "rad/s", "qdd": "rad/s^2", "eta": "kg^0.5 m",
         "joint_torque": "N.m", "joint_torque_rigid": "N.m", "elastic_displacement": "m",
         "total_position": "m", "commanded_torque": "N.m", "applied_torque": "N.m",
         "reference": "rad", "rate_reference": "rad/s", "tracking_error": "rad",
         "work": "J", "energy": "J", "base_pose": "m m m - - - -", "switches": "s - - J -",
         "attitude_error": "rad", "momentum": "N.s N.s N.s N.m.s N.m.s N.m.s",
         # the viewer's frames (maneuver/viewer/frames.py): node positions, rotations
         "nodes": "m", "rigid_nodes": "m", "origin": "m", "rotation": "-",
         "elastic_rotation": "rad", "elements": "-"}


def _label_units(name: str, obj) -> None:
    """h5py visitor: a ``units`` attribute on every dataset without one (:data:`UNITS`;
    the monitor's other series "-"; the viewer's colour ``values`` carry the group's
    ``colour_unit``)."""
    if isinstance(obj, h5py.Dataset) and "units" not in obj.attrs:
        leaf = name.rsplit("/", 1)[-1]
        if leaf == "values" and name.startswith("viewer/"):
            obj.attrs["units"] = str(obj.file["viewer"].attrs.get("colour_unit", "-"))
            return
        obj.attrs["units"] = UNITS.get(leaf, "-")


def _write_sections(g: h5py.Group, s) -> None:
    """A body's section forces, stations and stresses (docs/results-format.md)."""
    ds = g.create_dataset("section_forces", data=s.forces, dtype="f8")
    ds.attrs["components"] = "N Vy Vz T My Mz"
    ds.attrs["units"] = "N N N N.m N.m N.m"
    ds.attrs["recovery"] = s.recovery
    g.create_dataset("stations", data=s.stations, dtype="f8").attrs["units"] = "m"
    if s.nastran:
        nf = g.create_dataset("nastran_element_forces", data=nastran_element_forces(s.forces),
                              dtype="f8")
        nf.attrs["components"] = " ".join(NASTRAN_COMPONENTS)
        nf.attrs["units"] = "N.m N.m N N N N.m"
        nf.attrs["ends"] = "A (GA) B (GB)"
    if s.stress is not None:
        st = g.create_dataset("stress", data=s.stress, dtype="f8")
        st.attrs["components"] = "normal torsion von_mises"
        st.attrs["units"] = "Pa"
        if s.allowable is not None:
            st.attrs["allowable_stress"] = s.allowable


def _write_reactions(g: h5py.Group, rs: JointReactions) -> None:
    """Every joint's reaction (docs/results-format.md)."""
    g.attrs["elastic"] = rs.elastic
    for joint, w in rs.wrench.items():
        ds = g.require_group(joint).create_dataset("reaction", data=w, dtype="f8")
        ds.attrs["components"] = REACTION_COMPONENTS
        ds.attrs["units"] = "N N N N.m N.m N.m"
        ds.attrs["frame"] = "joint (the child body's frame; moments about the joint point)"


def _read_reactions(f: h5py.File) -> JointReactions | None:
    g = f["outputs"].get("joints")
    if not isinstance(g, h5py.Group) or "elastic" not in g.attrs:
        return None
    return JointReactions({j: x["reaction"][()] for j, x in g.items()
                           if isinstance(x, h5py.Group) and "reaction" in x},
                          str(g.attrs["elastic"]))


def _read_sections(f: h5py.File) -> dict:
    out = {}
    for name, g in f["outputs"].items():
        if "section_forces" in g:
            st = g["stress"] if "stress" in g else None
            out[name] = BodySections(
                g["section_forces"][()], g["stations"][()],
                str(g["section_forces"].attrs["recovery"]),
                None if st is None else st[()],
                float(st.attrs["allowable_stress"]) if st is not None
                and "allowable_stress" in st.attrs else None,
                "nastran_element_forces" in g)
    return out


def read_results(path: Path) -> SlewResults:
    """Read a results file.

    Parameters
    ----------
    path
        A file written by :func:`write_results` (``maneuver run -o``); one that is not
        raises :class:`~modal_db.errors.ModalDbError` naming it.
    """
    from modal_db.errors import ModalDbError

    path = Path(path)
    try:
        r = _read(path)
    except (OSError, KeyError, ValueError, TypeError) as exc:
        why = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ModalDbError(f"{path}: expected a results file of maneuver run, got a file "
                           f"that does not read as one ({why[:80]})") from None
    _check_shapes(path, r)
    return r


def _check_shapes(path: Path, r: SlewResults) -> None:
    """The datasets of a results file agree with each other: one sample axis of len(t) and
    one joint axis; a damaged file is a one-line ModalDbError naming the dataset."""
    from modal_db.errors import ModalDbError

    def bad(name: str, expected: str, got: object) -> ModalDbError:
        return ModalDbError(f"{path}: {name}: expected {expected}, got {got}")

    version = r.attrs.get("schema_version")
    if isinstance(version, bool) or not isinstance(version, int) or version != RESULTS_SCHEMA:
        raise bad("schema_version attribute", f"the integer {RESULTS_SCHEMA}", repr(version)[:40])
    if r.t.ndim != 1 or len(r.t) < 1 or np.any(np.diff(r.t) < 0):
        raise bad("/t", "one or more times in increasing order", f"shape {r.t.shape}")
    nt, nq = len(r.t), len(r.joints)
    for name, x, shape in [("/q", r.q, (nt, nq)), ("/qd", r.qd, (nt, nq)),
                           ("/qdd", r.qdd, (nt, nq)), ("/joint_torque", r.torque, (nt, nq)),
                           ("/joint_torque_rigid", r.torque_rigid, (nt, nq))] + [
            (f"/outputs/{p}/elastic_displacement", x, (nt, 3)) for p, x in r.elastic.items()] + [
            (f"/outputs/{p}/total_position", x, (nt, 3)) for p, x in r.total.items()] + [
            (f"/outputs/joints/{j}/reaction", x, (nt, 6))
            for j, x in (r.reactions.wrench.items() if r.reactions is not None else ())]:
        if x.shape != shape:
            raise bad(name, f"shape {shape} (samples, joints or xyz)", f"shape {x.shape}")
        if not np.issubdtype(x.dtype, np.number):
            raise bad(name, "numbers", str(x.dtype))


def compare_results(r: SlewResults, ref: SlewResults,
                    names: tuple[str, str] = ("the results", "the reference")) -> dict:
    """Each shared point's max |diff| / peak of the elastic displacement and each joint's of
    the torque, r against ref (:func:`elastic_difference`), with the peaks of ref.

    Parameters
    ----------
    r
        The run compared.
    ref
        The reference it is compared with (its samples are interpolated at r's, so its time
        span must cover r's).
    names
        What r and ref are called in an error's message (their files, on the command line).

    Returns
    -------
    dict
        ``{"points": {name: (difference, peak m)}, "torques": {joint: (difference, peak N m)},
        "span": (first, last time compared, s)}``

    Raises
    ------
    ModalDbError
        If ref's time span does not cover r's samples (the interpolation would hold ref's
        end values there, and the difference would mean nothing), or if the two share no
        output point and no joint.
    """
    from modal_db.errors import ModalDbError

    (t0, t1), (f0, f1) = (float(r.t[0]), float(r.t[-1])), (float(ref.t[0]), float(ref.t[-1]))
    # Endpoints of equal spans may differ by the rounding of the time grids (~1e-15 of the
    # span); 1e-9 of it is far above that and far below a sample of any run.
    slack = 1e-9 * max(f1 - f0, t1 - t0, 1.0)
    if t0 < f0 - slack or t1 > f1 + slack:
        raise ModalDbError(
            f"{names[0]} against {names[1]}: expected the reference's time span to cover the "
            f"samples compared, got t = {t0:.6g} to {t1:.6g} s against t = {f0:.6g} to "
            f"{f1:.6g} s")
    points = {p: (elastic_difference(r, ref, p),
                  float(np.linalg.norm(ref.elastic[p], axis=1).max()))
              for p in ref.elastic if p in r.elastic}
    torques = {name: (torque_difference(r, ref, r.joints.index(name), j),
                      float(np.abs(ref.torque[:, j]).max()))
               for j, name in enumerate(ref.joints) if name in r.joints}
    if not points and not torques:
        raise ModalDbError(
            f"{names[0]} against {names[1]}: expected an output point or a joint in common, "
            f"got points {_listed(r.elastic)} and joints {_listed(r.joints)} against points "
            f"{_listed(ref.elastic)} and joints {_listed(ref.joints)}")
    return {"points": points, "torques": torques, "span": (t0, t1)}


def _listed(names, limit: int = 60) -> str:
    """Names as one short list for a message."""
    text = ", ".join(map(repr, names)) or "none"
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _read(path: Path) -> SlewResults:
    with h5py.File(path, "r") as f:
        points = [p for p in f["outputs"] if "elastic_displacement" in f["outputs"][p]]
        elastic = {p: f["outputs"][p]["elastic_displacement"][()] for p in points}
        total = {p: f["outputs"][p]["total_position"][()] for p in points}
        mon = {k: f["monitor"][k][()] for k in f["monitor"] if k != "switches"}
        return SlewResults(
            t=f["t"][()], joints=tuple(s.decode() if isinstance(s, bytes) else s
                                       for s in f["joints"][()]),
            q=f["q"][()], qd=f["qd"][()], qdd=f["qdd"][()], eta=f["eta"][()],
            elastic=elastic, total=total, torque=f["joint_torque"][()],
            torque_rigid=f["joint_torque_rigid"][()], monitor=mon,
            switches=f["monitor"]["switches"][()], sections=_read_sections(f),
            reactions=_read_reactions(f), control=_read_control(f),
            attrs={k: (v.item() if hasattr(v, "item") else v) for k, v in f.attrs.items()})


def _read_control(f: h5py.File) -> dict:
    """``/control`` as :attr:`SlewResults.control` (empty without torque-driven joints)."""
    if "control" not in f:
        return {}
    g = f["control"]
    out = {j: {k: g[j][k][()] for k in g[j]} for j in g if isinstance(g[j], h5py.Group)}
    out[""] = {k: g[k][()] for k in g if isinstance(g[k], h5py.Dataset)}
    return out


def _csv_bytes(rows) -> bytes:
    text = io.StringIO(newline="")
    csv.writer(text).writerows(rows)
    return text.getvalue().encode()


def write_csv(folder: Path, r: SlewResults, outputs: OutputSet | None = None) -> list[Path]:
    """One CSV per output point (t, joint angles in deg, elastic and total x, y, z), one of
    the monitor, each body's section envelope, each joint's reaction (``<joint>_reaction
    .csv``: t and the six components, joint frame) and, with torque-driven joints,
    ``control.csv`` (:func:`_control_rows`), as part of ``outputs`` (or a set of their
    own)."""
    folder = Path(folder)
    written = []
    with within(outputs) as outs:
        for p in r.elastic:
            rows = [["t_s"] + [f"{j}_deg" for j in r.joints]
                    + [f"elastic_{c}_m" for c in "xyz"] + [f"total_{c}_m" for c in "xyz"]]
            rows += [[f"{r.t[i]:.9g}"] + [f"{v:.9g}" for v in np.degrees(r.q[i])]
                     + [f"{v:.9g}" for v in r.elastic[p][i]]
                     + [f"{v:.9g}" for v in r.total[p][i]] for i in range(len(r.t))]
            written.append(outs.write(folder / f"{p}.csv", _csv_bytes(rows)))
        keys = [k for k in r.monitor if np.ndim(r.monitor[k]) == 1]
        rows = [["t_s"] + keys + [f"torque_{j}_Nm" for j in r.joints]]
        rows += [[f"{r.t[i]:.9g}"] + [f"{r.monitor[k][i]:.9g}" for k in keys]
                 + [f"{v:.9g}" for v in r.torque[i]] for i in range(len(r.t))]
        written.append(outs.write(folder / "monitor.csv", _csv_bytes(rows)))
        for body, s in r.sections.items():
            written.append(outs.write(folder / f"{body}_section_envelope.csv",
                                      _csv_bytes(_envelope_rows(s, r.t))))
        if r.control:
            written.append(outs.write(folder / "control.csv", _csv_bytes(_control_rows(r))))
        for joint, w in (r.reactions.wrench.items() if r.reactions is not None else ()):
            rows = [["t_s"] + [f"{c}_{u}" for c, u in zip(REACTION_COMPONENTS.split(),
                                                          ("N",) * 3 + ("Nm",) * 3)]]
            rows += [[f"{r.t[i]:.9g}"] + [f"{x:.9g}" for x in w[i]] for i in range(len(r.t))]
            written.append(outs.write(folder / f"{joint}_reaction.csv", _csv_bytes(rows)))
    return written


#: The columns of control.csv per torque-driven joint: (results name, column, scale).
_CONTROL_COLUMNS = (("commanded_torque", "commanded_Nm", 1.0),
                    ("applied_torque", "applied_Nm", 1.0),
                    ("reference", "reference_deg", 180.0 / np.pi),
                    ("tracking_error", "tracking_error_deg", 180.0 / np.pi))


def _control_rows(r: SlewResults) -> list:
    """control.csv: t, each torque-driven joint's commanded and applied torque, reference and
    tracking error (reference less angle), and the torques' work and the model's energy
    (J; an engine's run has no energy column)."""
    joints = [j for j in r.control if j and j != "base"]
    cols = [(f"{j}_{c}", r.control[j][n] * k) for j in joints for n, c, k in _CONTROL_COLUMNS
            if n in r.control[j]]
    if "base" in r.control:  # a torque-driven free base: its torque and error, base axes
        b = r.control["base"]
        cols += [(f"base_{n}_{x}_{u}", b[n][:, i] * k) for n, u, k in
                 (("applied_torque", "Nm", 1.0), ("attitude_error", "deg", 180.0 / np.pi))
                 for i, x in enumerate("xyz")]
    cols += [(f"{n}_J", r.control[""][n]) for n in ("work", "energy") if n in r.control.get("", {})]
    rows = [["t_s"] + [c for c, _ in cols]]
    rows += [[f"{r.t[i]:.9g}"] + [f"{x[i]:.9g}" for _, x in cols] for i in range(len(r.t))]
    return rows


#: Units of the envelope's columns (:func:`maneuver.section_loads.envelope`).
_ENVELOPE_UNITS = {"max_N": "N", "max_Vy": "N", "max_Vz": "N", "max_T": "Nm", "max_My": "Nm",
                   "max_Mz": "Nm", "bending": "Nm", "bending_t": "s", "von_mises": "Pa",
                   "von_mises_t": "s"}


def _envelope_rows(s: BodySections, t: np.ndarray) -> list:
    """A body's section-force envelope, one row per element end."""
    env = envelope(s, t)
    names = [k for k in _ENVELOPE_UNITS if k in env]
    rows = [["element", "end", "station_m"] + [f"{k}_{_ENVELOPE_UNITS[k]}" for k in names]]
    for e in range(s.forces.shape[1]):
        for end in range(2):
            rows.append([e + 1, end + 1, f"{s.stations[e, end]:.9g}"]
                        + [f"{env[k][e, end]:.9g}" for k in names])
    return rows


def _png(fig, dpi: int) -> bytes:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    plt.close(fig)
    return buf.getvalue()


def write_plots(folder: Path, r: SlewResults, title: str,
                outputs: OutputSet | None = None) -> list[Path]:
    """outputs.png (elastic displacement of each point), joints.png (angles, rates, torques),
    monitor.png (the validity monitor against its thresholds), section_envelope.png (with
    section forces), control.png (torque-driven joints: :func:`_control_png`), as part of
    ``outputs`` (or a set of their own)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .system_modes import THRESHOLDS

    folder = Path(folder)
    images = []
    fig, axes = plt.subplots(len(r.elastic) or 1, 1, figsize=(8, 3 * max(len(r.elastic), 1)),
                             squeeze=False)
    for ax, p in zip(axes[:, 0], r.elastic):
        for c, lab in enumerate("xyz"):
            if np.abs(r.elastic[p][:, c]).max() > 0:
                ax.plot(r.t, r.elastic[p][:, c], label=f"{lab}")
        ax.set_title(f"{title}: elastic displacement of {p}")
        ax.set_xlabel("t [s]")
        ax.set_ylabel("m (base frame)")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    images.append(("outputs.png", _png(fig, 100)))

    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    for j, name in enumerate(r.joints):
        axes[0].plot(r.t, np.degrees(r.q[:, j]), label=name)
        axes[1].plot(r.t, np.degrees(r.qd[:, j]), label=name)
        axes[2].plot(r.t, r.torque[:, j], label=f"{name} total")
        axes[2].plot(r.t, r.torque_rigid[:, j], ls="--", label=f"{name} rigid")
    for ax, lab in zip(axes, ("angle [deg]", "rate [deg/s]", "torque [N m]")):
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_title(f"{title}: joints")
    axes[2].set_xlabel("t [s]")
    fig.tight_layout()
    images.append(("joints.png", _png(fig, 100)))

    names = [k for k in ("error_estimate",) + tuple(THRESHOLDS) if k in r.monitor]
    levels = dict(THRESHOLDS, error_estimate=float(r.attrs.get("tolerance", 0.01)))
    if names:
        fig, axes = plt.subplots(len(names), 1, figsize=(8, 2.4 * len(names)), sharex=True,
                                 squeeze=False)
        for ax, k in zip(axes[:, 0], names):
            ax.plot(r.t, r.monitor[k])
            ax.axhline(levels[k], color="r", ls="--",
                       label="tolerance" if k == "error_estimate" else "reference level")
            ax.set_ylabel(k.replace("_", " "))
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
        axes[0, 0].set_title(f"{title}: validity monitor")
        axes[-1, 0].set_xlabel("t [s]")
        fig.tight_layout()
        images.append(("monitor.png", _png(fig, 100)))
    if r.sections:
        images.append(("section_envelope.png", _envelope_png(r, title, plt)))
    if r.control:
        images.append(("control.png", _control_png(r, title, plt)))
    with within(outputs) as outs:
        return [outs.write(folder / name, data) for name, data in images]


def _control_png(r: SlewResults, title: str, plt) -> bytes:
    """The torque-driven joints: commanded (dashed) and applied torques, the tracking error,
    and the energy balance (the torques' work against the change of kinetic plus elastic
    energy, where the run has it)."""
    joints = [j for j in r.control if j and j != "base"]
    e = r.control.get("", {})
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    for j in joints:
        c = r.control[j]
        line, = axes[0].plot(r.t, c["applied_torque"], label=f"{j} applied")
        axes[0].plot(r.t, c["commanded_torque"], ls="--", color=line.get_color(),
                     label=f"{j} commanded")
        axes[1].plot(r.t, np.degrees(c["tracking_error"]), label=j)
    if "work" in e:
        axes[2].plot(r.t, e["work"], label="work of the torques")
    if "energy" in e:
        axes[2].plot(r.t, e["energy"] - e["energy"][0], ls="--",
                     label="change of kinetic + elastic energy")
    for ax, lab in zip(axes, ("torque [N m]", "tracking error [deg]", "energy [J]")):
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_title(f"{title}: torque-driven joints")
    axes[2].set_xlabel("t [s]")
    fig.tight_layout()
    return _png(fig, 100)


def _envelope_png(r: SlewResults, title: str, plt) -> bytes:
    """The envelope of the resultant bending moment along each body over the run: the
    largest sqrt(M_y^2 + M_z^2) at every element end against its station."""
    fig, axes = plt.subplots(len(r.sections), 1, figsize=(8, 3 * len(r.sections)),
                             squeeze=False)
    for ax, (body, s) in zip(axes[:, 0], r.sections.items()):
        env = envelope(s, r.t)["bending"].ravel()
        x = s.stations.ravel()
        order = np.argsort(x, kind="stable")
        ax.plot(x[order], env[order], marker=".")
        ax.set_title(f"{title}: bending moment envelope of {body} ({s.recovery})")
        ax.set_xlabel("station [m]")
        ax.set_ylabel("max |M| [N m]")
        ax.grid(alpha=0.3)
    fig.tight_layout()
    return _png(fig, 100)


def elastic_difference(r: SlewResults, ref: SlewResults, point: str) -> float:
    """max |u - u_ref| / max |u_ref| of a point's elastic displacement, at r's samples with
    the reference interpolated there (linearly: give the finer-sampled run as ``ref``; a
    0.65 Hz swing sampled every 70 ms would otherwise be off by ~1 % from interpolation
    alone)."""
    y = np.column_stack([np.interp(r.t, ref.t, ref.elastic[point][:, k]) for k in range(3)])
    return float(np.abs(r.elastic[point] - y).max()
                 / np.linalg.norm(ref.elastic[point], axis=1).max())


def torque_difference(r: SlewResults, ref: SlewResults, joint: int,
                      ref_joint: int | None = None) -> float:
    """max |tau - tau_ref| / max |tau_ref| of a joint's torque (column ``joint`` of r,
    ``ref_joint`` of ref, default the same), sampled as :func:`elastic_difference`; 0 if the
    reference torque is zero throughout."""
    j = joint if ref_joint is None else ref_joint
    y = np.interp(r.t, ref.t, ref.torque[:, j])
    peak = float(np.abs(ref.torque[:, j]).max())
    return float(np.abs(r.torque[:, joint] - y).max() / peak) if peak else 0.0


def _sweep_columns(res) -> list[tuple[str, np.ndarray]]:
    """(header, column) of a sweep's table, one row per slew."""
    cols = [("duration_s", res.duration)]
    for j, p in enumerate(res.points):
        cols += [(f"{p}_peak_m", res.peak[:, j]), (f"{p}_residual_m", res.residual[:, j]),
                 (f"{p}_settling_s", res.settling[:, j])]
    for j, name in enumerate(res.joints):
        cols.append((f"{name}_peak_torque_Nm", res.torque[:, j]))
    cols.append(("rate_ratio", res.rate_ratio))
    for body, x in res.peak_stress.items():
        cols.append((f"{body}_peak_stress_Pa", x))
    return cols


def write_sweep(folder: Path, res, title: str, shortest=()) -> list[Path]:
    """sweep.csv and sweep.h5 (the table, one row per slew; the shortest durations found,
    if any) and sweep.png (peak, residual, settling and torque against duration, one curve
    per profile), replaced as a set (:class:`modal_db.outputs.OutputSet`)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder = Path(folder)
    cols = _sweep_columns(res)
    csv_path, h5_path, png_path = (folder / f"sweep.{x}" for x in ("csv", "h5", "png"))
    table = _csv_bytes([["profile"] + [h for h, _ in cols]] + [
        [res.profile[r]] + [f"{c[r]:.10g}" for _, c in cols] for r in range(len(res.duration))])
    image = io.BytesIO()
    with h5py.File(image, "w") as f:
        f.attrs["scenario"] = res.source
        f.attrs["units"] = "SI"
        f.create_dataset("profile", data=np.array(res.profile, dtype=object),
                         dtype=h5py.string_dtype())
        for h, c in cols:
            f.create_dataset(h, data=c, dtype="f8")
        if shortest:
            g = f.create_group("shortest")
            for s in shortest:
                g.attrs[s.profile] = np.nan if s.duration is None else s.duration
    from .system_modes import THRESHOLDS

    p0 = res.points[0]
    settling = "settling time of " + p0 if np.isfinite(res.settling).any() else \
        "settling time (no [sweep] band, or never settled)"
    panels = [("peak elastic displacement of " + p0, res.peak[:, 0], "m"),
              ("residual vibration of " + p0, res.residual[:, 0], "m"),
              (settling, res.settling[:, 0], "s"),
              ("peak joint torque", res.torque.max(axis=1) if res.torque.size
               else np.zeros(len(res.duration)), "N m")]
    fig, axes = plt.subplots(2, 2, figsize=(11, 7), squeeze=False)
    for ax, (name, y, unit) in zip(axes.ravel(), panels):
        for prof in dict.fromkeys(res.profile):
            sel = np.array([p == prof for p in res.profile])
            ax.plot(res.duration[sel], y[sel], ".-", label=prof, ms=3)
        for s in shortest:
            if s.duration is not None and name.startswith("residual"):
                ax.axvline(s.duration, ls=":", lw=0.8)
        over = res.rate_ratio > THRESHOLDS["rate_ratio"]
        if over.any():  # where the monitor says the quasistatic model may not hold
            ax.axvspan(res.duration.min(), res.duration[over].max(), color="0.85", zorder=0,
                       label=f"rate ratio > {THRESHOLDS['rate_ratio']:g}")
        ax.set_title(name, fontsize=10)
        ax.set_xlabel("slew duration [s]")
        ax.set_ylabel(unit)
        if name.startswith(("residual", "peak")):
            ax.set_yscale("log")
        ax.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    return _write_table_set(csv_path, table, h5_path, image.getvalue(), png_path,
                            _png(fig, 110))


def _write_table_set(csv_path: Path, table: bytes, h5_path: Path, h5: bytes, png_path: Path,
                     png: bytes) -> list[Path]:
    """A sweep's table, its HDF5 file and its plot written as one set: all new, or all as
    they were (:class:`modal_db.outputs.OutputSet`)."""
    with OutputSet() as outs:
        outs.write(csv_path, table)
        outs.write(h5_path, h5)
        outs.write(png_path, png)
    return [csv_path, h5_path, png_path]


def _gain_columns(res) -> list[tuple[str, np.ndarray]]:
    """(header, column) of a gain sweep's table (:class:`maneuver.gain_sweep.GainResult`),
    one row per value of the swept parameter."""
    s, j = res.spec, res.spec.joint
    unit = {"kp": "Nm_per_rad", "kd": "Nms_per_rad", "ki": "Nm_per_rads", "scale": ""}[s.gain]
    cols = [(f"{j}_{s.gain}" + (f"_{unit}" if unit else ""), res.values),
            ("diverged", res.diverged.astype(float)), (f"{j}_settling_s", res.settling),
            (f"{j}_overshoot", res.overshoot), (f"{j}_peak_tracking_error_rad", res.tracking),
            (f"{j}_peak_torque_Nm", res.torque)]
    for k, p in enumerate(s.points):
        cols += [(f"{p}_peak_m", res.peak[:, k]), (f"{p}_residual_m", res.residual[:, k]),
                 (f"{p}_settling_s", res.point_settling[:, k]),
                 (f"{p}_growth_per_s", res.growth[:, k])]
    cols.append(("rate_ratio", res.rate_ratio))
    return cols


def write_gain_sweep(folder: Path, res, title: str) -> list[Path]:
    """sweep.csv and sweep.h5 (one row per value of the swept gain, the diverged ones
    marked, their reasons in the file) and sweep.png (settling time, overshoot, residual
    vibration and its growth rate, peak torque and peak tracking error against the gain),
    replaced as a set (:class:`modal_db.outputs.OutputSet`), as :func:`write_sweep`."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter

    folder = Path(folder)
    cols = _gain_columns(res)
    csv_path, h5_path, png_path = (folder / f"sweep.{x}" for x in ("csv", "h5", "png"))
    table = _csv_bytes([[h for h, _ in cols]] + [
        [f"{c[r]:.10g}" for _, c in cols] for r in range(len(res.values))])
    image = io.BytesIO()
    with h5py.File(image, "w") as f:
        f.attrs.update({"scenario": res.source, "units": "SI; angles in rad",
                        "joint": res.spec.joint, "gain": res.spec.gain,
                        "band": res.spec.band, "motion_end_s": res.motion_end,
                        "slew_rad": res.slew_angle})
        for h, c in cols:
            f.create_dataset(h, data=c, dtype="f8")
        f.create_dataset("diverged_reason", data=np.array(res.reason, dtype=object),
                         dtype=h5py.string_dtype())
    x, bad = res.values, res.diverged
    p0 = res.spec.points[0] if res.spec.points else None
    nan = np.full(len(x), np.nan)
    panels = [(f"settling time of {res.spec.joint} ({100 * res.spec.band:g} % of the slew)",
               res.settling, "s"),
              ("overshoot", 100 * res.overshoot, "% of the slew"),
              (f"residual vibration of {p0}", res.residual[:, 0] if p0 else nan, "m"),
              (f"growth rate of {p0}'s vibration", res.growth[:, 0] if p0 else nan, "1/s"),
              (f"peak torque of {res.spec.joint}", res.torque, "N m"),
              ("peak tracking error", res.tracking, "rad")]
    fig, axes = plt.subplots(2, 3, figsize=(13, 7), squeeze=False)
    log_x = x.min() > 0 and x.max() > 10 * x.min()
    for ax, (name, y, unit) in zip(axes.ravel(), panels):
        ax.set_title(name, fontsize=10)
        ax.set_xlabel(f"{res.spec.joint} {res.spec.gain}")
        if not np.isfinite(y).any():  # e.g. no oscillation to fit a growth rate to
            ax.text(0.5, 0.5, "no values", ha="center", va="center", transform=ax.transAxes)
            continue
        ax.plot(x[~bad], y[~bad], ".-", ms=4)
        if bad.any():  # where the loop diverged: no measure, the gains marked
            for v in x[bad]:
                ax.axvline(v, color="tab:red", lw=0.8, alpha=0.6)
            ax.plot([], [], color="tab:red", lw=0.8, label="diverged")
            ax.legend(fontsize=8)
        if name.startswith("growth"):
            ax.axhline(0.0, color="0.5", lw=0.6)
        finite = y[~bad][np.isfinite(y[~bad])]
        if name.startswith("residual") and len(finite) and finite.min() > 0:
            ax.set_yscale("log")
        if log_x:
            ax.set_xscale("log")
            ax.xaxis.set_minor_formatter(NullFormatter())
            if len(x) <= 8:  # a few gains: each one labelled, not only the decades
                ax.set_xticks(x, [f"{v:.3g}" for v in x])
        ax.set_ylabel(unit)
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    return _write_table_set(csv_path, table, h5_path, image.getvalue(), png_path,
                            _png(fig, 110))
