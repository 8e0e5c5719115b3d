"""Helpers the tests share that the product does not need: synthetic viewer frames and a
frame Jacobian from Pinocchio's own routine (the reference the node Jacobians are checked
against)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from maneuver.viewer.frames import DEFAULT_FPS, PALETTE, BodyFrames, Frames


def node_frame_ids(structure) -> np.ndarray:
    """Pinocchio frame ids of every FE node, in global node order, shape (N,)."""
    return np.concatenate([structure.tree.node_frames[b] for b in structure.meshes])


def frame_jacobian(tree, q: np.ndarray, frame: int) -> np.ndarray:
    """6 x nq Jacobian of a frame w.r.t. the scenario angles, LOCAL_WORLD_ALIGNED (linear rows
    first), base at rest. (Pinocchio imported here: the viewer tests' child programs import
    this module for synthetic_frames and must stay as light as they were.)"""
    import pinocchio as pin

    from modal_db.kinematics import pin_configuration

    data = tree.model.createData()
    J = pin.computeFrameJacobian(tree.model, data, pin_configuration(tree, q), frame,
                                 pin.LOCAL_WORLD_ALIGNED)
    return J[:, tree.v_index].copy()


def synthetic_frames(n_bodies: int = 2, n_nodes: int = 9, n_frames: int = 3600,
                     fps: float = DEFAULT_FPS, length: float = 10.0,
                     names: Sequence[str] | None = None) -> Frames:
    """A chain of straight beams swinging and vibrating, for size measurements and tests:
    ``n_bodies`` beams of ``n_nodes`` nodes, ``n_frames`` frames at ``fps``. The first beam
    is clamped along x, each next one hinged at the previous tip and unfolding from 90 deg to
    0; every beam bends in its first cantilever-like shape at 0.7 Hz."""
    t = np.arange(n_frames) / fps
    names = list(names or [f"B{i + 1}" for i in range(n_bodies)])
    s = np.linspace(0.0, length, n_nodes)
    bend = (s / length) ** 2
    bodies = {}
    origin = np.zeros((n_frames, 3))
    heading = np.zeros(n_frames)
    for j, name in enumerate(names):
        if j:
            heading = heading + np.radians(90.0) * (1 - t / max(t[-1], 1e-9))
        c, sn = np.cos(heading), np.sin(heading)
        R = np.zeros((n_frames, 3, 3))
        R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1], R[:, 2, 2] = c, -sn, sn, c, 1.0
        rigid = origin[:, None, :] + s[None, :, None] * R[:, None, :, 0]
        w = 0.1 * np.sin(2 * np.pi * 0.7 * t + j)
        total = rigid + (w[:, None] * bend[None, :])[:, :, None] * R[:, None, :, 1]
        bodies[name] = BodyFrames(
            "beam", np.stack([np.arange(n_nodes - 1), np.arange(1, n_nodes)], axis=1),
            total.astype(np.float32), rigid.astype(np.float32), R.astype(np.float32),
            origin.astype(np.float32), np.zeros((n_frames, 3), np.float32),
            PALETTE[j % len(PALETTE)], 0.1, {})
        origin = rigid[:, -1, :]
    return Frames(t, bodies, None, f"synthetic: {n_bodies} beams x {n_nodes} nodes, "
                  f"{n_frames} frames")


def command_argv(command: str, path, tmp):
    """(entry point, argv) of one command on scenario ``path`` writing into folder ``tmp``:
    ``modes``, ``build`` (``build2``: two workers), ``study``, ``run`` (``run-direct``,
    ``run-ff``: the full-order references)."""
    from maneuver.cli import main as maneuver
    from modal_db.cli import main as modal_db

    if command == "modes":
        return modal_db, ["modes", str(path)]
    if command in ("build", "build2"):
        workers = ["--workers", "2"] if command == "build2" else []
        return modal_db, ["build", str(path), "-o", str(tmp / "db.h5"), "-q"] + workers
    if command == "study":
        return maneuver, ["study", str(path), "-o", str(tmp / "study")]
    method = {"run-direct": ["--method", "direct"],
              "run-ff": ["--method", "floating-frame"]}.get(command, [])
    return maneuver, ["run", str(path), "-o", str(tmp / "r.h5"), "--fps", "0"] + method


def run_edited(source, old: str, new: str, command: str, tmp, prepare=None):
    """Run ``command`` (:func:`command_argv`) on a copy of scenario ``source`` with ``old``
    replaced by ``new`` once, written to ``tmp/s.toml``; ``prepare(text) -> text`` edits it
    further first. Returns (status, stderr lines, whether the folder holds exactly what it
    held before the command), for the bad-input families to assert on. The command must
    finish within 60 s: a guard against hangs, not a benchmark."""
    import time

    text = source.read_text()
    assert old in text, old
    text = text.replace(old, new, 1)
    path = tmp / "s.toml"
    path.write_text(prepare(text) if prepare else text)
    before = sorted(p.name for p in tmp.iterdir())
    main, argv = command_argv(command, path, tmp)
    t0 = time.perf_counter()
    status = main(argv)
    assert time.perf_counter() - t0 < 60
    return status, sorted(p.name for p in tmp.iterdir()) == before


def nastran_card(name: str, *fields) -> str:
    """One bulk data card in free-field format, continuation lines of eight fields after
    the first line's eight: None is a blank field, an int an integer, a float a real with
    every digit of its repr (Nastran reals need a decimal point: 1e-05 is written 1.e-05)."""
    def field(v) -> str:
        if v is None:
            return ""
        if isinstance(v, bool):
            raise TypeError("a bulk data field is not a bool")
        if isinstance(v, (int, np.integer)):
            return str(int(v))
        if isinstance(v, (float, np.floating)):
            s = repr(float(v))
            return s if "." in s else s.replace("e", ".e")
        return str(v)

    items = [field(v) for v in fields]
    lines = [",".join([name] + items[:8])]
    for k in range(8, len(items), 8):
        lines.append("," + ",".join(items[k:k + 8]))
    return "\n".join(lines) + "\n"


def write_deck(path, cards, head: str = "") -> None:
    """A bulk data file of ``cards`` (strings of :func:`nastran_card`), ``head`` first."""
    from pathlib import Path

    Path(path).write_text(head + "".join(cards))


def fresh_state_matrices(structure, q, v, a, loads, floating, base=None, geometric=False):
    """The full-order references' matrices at one time level computed the straightforward
    way, re-assembled from nothing in the base frame and turned into body axes with sparse
    products (what ``maneuver.fullorder`` did before it kept a model across steps):
    (asm, R, M_w, K_w (+ K_inertial + K_G), G or None, R^T f), see that module's docstring."""
    from maneuver.rigid import rigid_motion
    from modal_db.assembly import (
        assemble,
        axial_forces,
        body_rotations,
        geometric_stiffness_matrix,
        node_operator,
    )
    from modal_db.frames import skew
    from modal_db.loads import load_vector
    from modal_db.modes import stiffness_solver
    from modal_db.reduced import inertia_rate_load

    asm = assemble(structure, q)
    rm = rigid_motion(structure, asm, q, v, a, base)
    names = structure.model.body_names
    R = node_operator(structure, body_rotations(structure, asm))
    M, K = asm.M, asm.K
    Mw = (R.T @ M @ R).tocsc()
    Kw = (R.T @ K @ R).tocsc()
    G = None
    if floating:
        W = node_operator(structure, [skew(rm.omega[b]) for b in names], joint=0.0)
        A = node_operator(structure, [skew(rm.alpha[b]) for b in names], joint=0.0)
        G = (2.0 * (R.T @ M @ W @ R)).tocsc()
        Kw = (Kw + R.T @ M @ (A + W @ W) @ R).tocsc()
    w = np.array([rm.omega[names[b]] for b in asm.node_body])[:, :, None]  # (N, 3, 1)
    f = -(asm.T.T @ (asm.M_full @ rm.acceleration_full
                     + inertia_rate_load(structure, asm, w, w)[:, 0]))
    for spec, value in loads:
        if value != 0.0:
            f = f + value * load_vector(structure, asm, spec)
    if geometric:
        rigid = asm.rigid[:, list(asm.rigid_dirs)] if asm.free else None
        u_s = stiffness_solver(asm.K, asm.M, rigid, asm.reference_dofs)(f)
        KG = geometric_stiffness_matrix(structure, asm, axial_forces(structure, asm, u_s))
        Kw = (Kw + R.T @ KG @ R).tocsc()
    return asm, R, Mw, Kw, G, R.T @ f


def fresh_full_order(structure, t, q, v, a, loads, method="direct", points=(), base=None,
                     geometric=None, second_order=True):
    """The full-order reference integrated the straightforward way: every level's matrices
    from :func:`fresh_state_matrices`, the Newmark matrix factored afresh at every step.
    Returns (elastic: point -> (nt, 3), torque (nt, nq), energy (nt,))."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    from maneuver.integrators import hht_matrix, hht_step
    from modal_db.loads import point_map
    from modal_db.modes import rigid_projector
    from modal_db.reduced import jacobian_field
    from modal_db.second_order import path_elements, second_order_displacement

    floating = method == "floating-frame"
    path = path_elements(structure)
    index = [[pt.name for pt in structure.scenario.points].index(p) for p in points]
    geometric = floating if geometric is None else geometric
    nt, nq = len(t), q.shape[1]
    elastic = {p: np.zeros((nt, 3)) for p in points}
    torque, energy = np.zeros((nt, nq)), np.zeros(nt)

    def at(i):
        b = None if base is None else (base.q[i], base.v[i], base.a[i])
        out = fresh_state_matrices(structure, q[i], v[i], a[i],
                                   [(s, vals[i]) for s, vals in loads], floating, b, geometric)
        asm = out[0]
        # The mean-axis elastic field of a free base (maneuver.fullorder's docstring).
        P = (rigid_projector(asm.M, asm.rigid[:, list(asm.rigid_dirs)])[1] if asm.free
             else (lambda x: x))
        return (*out, P)

    asm, R, Mw, Kw, G, F, P = at(0)
    w, wd = np.zeros(asm.n), np.zeros(asm.n)
    wdd = spla.splu(Mw).solve(F)

    def record(i, asm, R, Mw, Kw, P):
        u = P(R @ w)
        u2 = second_order_displacement(structure, asm, u, path) if second_order else None
        for p, j in zip(points, index):
            elastic[p][i] = point_map(structure, asm, p)[:3] @ u
            if u2 is not None:
                elastic[p][i] += u2[j]
        if nq:
            torque[i] = jacobian_field(structure, asm).T @ P(R @ wdd)
        we, wde = R.T @ u, R.T @ P(R @ wd)
        energy[i] = 0.5 * wde @ (Mw @ wde) + 0.5 * we @ (Kw @ we)

    record(0, asm, R, Mw, Kw, P)
    restoring = Kw @ w if G is None else G @ wd + Kw @ w
    for i in range(nt - 1):
        dt = t[i + 1] - t[i]
        asm, R, Mw, Kw, G, F1, P = at(i + 1)
        solve = spla.splu(sp.csc_matrix(hht_matrix(Mw, G, Kw, dt))).solve
        w, wd, wdd, restoring = hht_step(w, wd, wdd, dt, solve, G, Kw, F1, F, restoring)
        F = F1
        record(i + 1, asm, R, Mw, Kw, P)
    return elastic, torque, energy


def scenario_toml(data: dict, prefix: str = "") -> str:
    """A scenario dict as TOML (tables of numbers, strings, booleans and flat lists)."""
    def value(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return '"' + v + '"'
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return repr(float(v)) if isinstance(v, float) else str(v)

    lines = [f"{k} = {value(v)}" for k, v in data.items() if not isinstance(v, dict)]
    for k, v in data.items():
        if isinstance(v, dict):
            lines += ["", f"[{prefix}{k}]", scenario_toml(v, f"{prefix}{k}.")]
    return "\n".join(lines)


# -- scenario tails of the torque-driven tests -------------------------------------------------
# The [slew] and [control] sections that tests/test_driven.py, test_driven_exudyn_3d.py,
# test_csi.py, test_gain_sweep.py and test_controller_exudyn.py append to their small arms
# and link: written once here, each test naming only what its scenario changes. The text is
# what those tests wrote by hand (they edit it with str.replace), so the layout is kept.


class Raw(str):
    """A value written into the TOML as it is (a ``str.format`` field of a template)."""


def _toml_value(v) -> str:
    if isinstance(v, Raw):
        return str(v)
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    return repr(v)


def slew_moves(duration, moves: dict, head: str = "", profile: str = "polynomial-345") -> str:
    """A ``[slew]`` section of ``duration`` s (``head``: further lines of it, each ending in a
    newline), one 3-4-5 ``move`` a joint: ``moves`` joint -> (to_deg, move duration s)."""
    text = f"\n[slew]\nduration = {_toml_value(duration)}\n{head}"
    for joint, (to_deg, move) in moves.items():
        text += (f'[[slew.joints.{joint}]]\ntype = "move"\nto_deg = {_toml_value(to_deg)}\n'
                 f'duration = {_toml_value(move)}\nprofile = "{profile}"\n')
    return text


def joint_laws(laws: dict) -> str:
    """``[control.joints.<joint>]`` tables, ``laws`` joint -> {field: value} in the file's
    order; a dict value is the joint's sub-table of that name (an open-loop ``torque``)."""
    text = ""
    for joint, fields in laws.items():
        text += f"[control.joints.{joint}]\n"
        subs = {k: v for k, v in fields.items() if isinstance(v, dict)}
        text += "".join(f"{k} = {_toml_value(v)}\n" for k, v in fields.items()
                        if k not in subs)
        for name, sub in subs.items():
            text += f"[control.joints.{joint}.{name}]\n" + "".join(
                f"{k} = {_toml_value(v)}\n" for k, v in sub.items())
    return text


#: The two-joint arms' PD gains (kp N m/rad, kd N m s/rad): the loop at ~14 rad/s, well
#: damped, on tests/data/arm_torque.toml and arm3d_torque.toml alike.
ARM_GAINS = {"shoulder": (2000.0, 200.0), "elbow": (800.0, 80.0)}


def arm_pd(shoulder_deg: float, elbow_deg: float) -> str:
    """The two-joint arms' PD slew: both joints moved from their start by the given angles
    (deg) on 3-4-5 polynomials in 0.25 s, a 0.3 s slew; PD with feed-forward on each
    (:data:`ARM_GAINS`), rotors of 0.5 kg m^2."""
    laws = {j: {"law": "pd", "kp": kp, "kd": kd, "feedforward": True, "rotor_inertia": 0.5}
            for j, (kp, kd) in ARM_GAINS.items()}
    return slew_moves(0.3, {"shoulder": (shoulder_deg, 0.25), "elbow": (elbow_deg, 0.25)}) \
        + joint_laws(laws)


def arm_bang_bang(shoulder: tuple, elbow: tuple, head: str = "") -> str:
    """The two-joint arms' open-loop slew of 0.3 s (``head``: further ``[slew]`` lines):
    each joint's torque a smoothed bang-bang, (magnitude N m, duration s, smoothing s,
    start s), rotors of 0.5 kg m^2."""
    def law(magnitude, duration, smoothing, start):
        return {"law": "torque", "rotor_inertia": 0.5,
                "torque": {"type": "bang-bang", "magnitude": magnitude, "duration": duration,
                           "smoothing": smoothing, "start": start}}
    return slew_moves(0.3, {}, head) + joint_laws({"shoulder": law(*shoulder),
                                                   "elbow": law(*elbow)})


#: The flexible link's hub under a PD reading the tip's angle seen from the hub (``point:
#: tip``, non-collocated) and the hub's own rate, perturbed by a 0.05 deg step of its
#: reference in 20 ms (tests/test_csi.py, test_gain_sweep.py, test_sensors.py). A template:
#: ``duration`` (s), ``kp``, ``kd``, ``rotor`` (kg m^2).
HUB_PERTURBED = slew_moves(Raw("{duration}"), {"hub": (0.05, 0.02)}) + joint_laws(
    {"hub": {"law": "pd", "kp": Raw("{kp}"), "kd": Raw("{kd}"), "measure": "point:tip",
             "measure_rate": "joint", "rotor_inertia": Raw("{rotor}")}})
