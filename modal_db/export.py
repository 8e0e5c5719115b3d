"""Writing plants (:mod:`modal_db.statespace`) to files: NumPy ``.npz``, MATLAB ``.mat``
(``scipy.io.savemat``; names become variables, name lists cell arrays) and JSON.

Variables: ``A``, ``B``, ``C``, ``D``, ``states``, ``inputs``, ``outputs``, ``q`` (rad),
``omega`` (rad/s), ``zeta``; an LPV family adds ``grid_joints``, ``grid_shape`` and one
``axis_<joint>`` (rad) per gridded joint. In ``.npz`` and JSON the family's matrices are
stacked first, ``A[p]`` the plant of grid point p (``q[p]``); in ``.mat`` last,
``A(:,:,p)``, as MATLAB users index. Each file is made in memory and written through
:class:`modal_db.outputs.OutputSet` (a temporary name, its room reserved, renamed when
complete; a full disk is one :class:`~modal_db.errors.StorageError` line, no ``.partial`` left).
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np

from .outputs import OutputSet

FORMATS = ("npz", "mat", "json")


def plant_variables(model) -> dict:
    """The variables of one :class:`~modal_db.statespace.Plant`."""
    return {"A": model.A, "B": model.B, "C": model.C, "D": model.D, "q": model.q,
            "omega": model.omega, "zeta": model.zeta, "states": list(model.states),
            "inputs": list(model.inputs), "outputs": list(model.outputs)}


def lpv_variables(family: dict) -> dict:
    """The variables of an LPV family (:func:`modal_db.statespace.lpv`)."""
    out = {k: family[k] for k in ("A", "B", "C", "D", "q", "omega", "zeta")}
    out.update(states=list(family["states"]), inputs=list(family["inputs"]),
               outputs=list(family["outputs"]), grid_joints=list(family["grid_joints"]),
               grid_shape=list(family["grid_shape"]))
    for name, axis in zip(family["grid_joints"], family["axes"]):
        out[f"axis_{name}"] = axis
    return out


def write(path: Path, variables: dict, fmt: str, stacked: bool) -> Path:
    """Write ``variables`` to ``path`` in ``fmt``; ``stacked``: an LPV family."""
    path = Path(path)
    buf = io.BytesIO()
    if fmt == "npz":
        np.savez(buf, **{k: np.asarray(v) for k, v in variables.items()})
    elif fmt == "mat":
        from scipy.io import savemat

        mat = {}
        for k, v in variables.items():
            if isinstance(v, list) and v and isinstance(v[0], str):
                mat[k] = np.array(v, dtype=object)  # a cell array of char
            elif stacked and k in ("A", "B", "C", "D", "q", "omega"):
                mat[k] = np.moveaxis(np.asarray(v), 0, -1)
            else:
                mat[k] = np.asarray(v)
        savemat(buf, mat, long_field_names=True)
    elif fmt == "json":
        text = json.dumps({k: np.asarray(v).tolist() if not isinstance(v, (list, str, float))
                           else v for k, v in variables.items()})
        buf.write(text.encode())
    else:
        raise ValueError(f"unknown format {fmt!r}")
    with OutputSet() as outs:
        outs.write(path, buf.getvalue())
    return path
