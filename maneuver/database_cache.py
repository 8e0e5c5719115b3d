"""The database a run uses: given, or the cache beside the scenario, reused, completed or built.

The policy, written down: without ``--db``, the database is ``<scenario>.db.h5`` next to the
scenario (:func:`modal_db.build.default_output`): reused when it was built for this
structure and complete, completed when it is partial, rebuilt when an older model version
wrote it, and refused (with a message) when it belongs to another structure, rather than
overwritten: it may have cost hours. A file given with ``--db`` is opened, never built over
(unless a build is asked for it, ``modal-db build --for -o``). Also the run's hashes
(:func:`scenario_hash`), which the results carry to say which inputs made them.

What it may touch: the database files and their lock; it integrates nothing.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from modal_db.errors import DatabaseError, DatabaseIncomplete
from modal_db.scenario import Scenario


def scenario_hash(scen, st_hash: str) -> str:
    """The hash of a run's inputs, as the results' ``scenario_hash`` attribute.

    Parameters
    ----------
    scen
        The scenario (:class:`maneuver.scenario.SlewScenario`), whose ``inputs_hash``
        covers the file's sections.
    st_hash
        The structure's hash (:func:`modal_db.store.structure_hash`).

    Returns
    -------
    str
        SHA-256 of both, hexadecimal.
    """
    return hashlib.sha256((st_hash + scen.inputs_hash).encode()).hexdigest()


def resolve_database(scen: Scenario, db_path: str | None, log,
                     st_hash: str | None = None, workers: int | None = None,
                     create: bool = False, structure=None) -> tuple[object, str]:
    """Open ``db_path``, or reuse / complete / build the cached database. Returns the opened
    database and a sentence saying which. ``st_hash``: the structure hash, if known. Two
    runs of one scenario: one builds the cache while the other waits for it
    (:func:`modal_db.lock.database_lock`), then reuses it. ``workers``: the build's local
    worker processes (:func:`modal_db.build.build_database`); ``create``: a ``db_path`` that
    does not exist is built there (``modal-db build --for -o``), not refused. ``structure``:
    the scenario's, if built (it is then neither built nor hashed again)."""
    from modal_db.build import default_output
    from modal_db.database import Database
    from modal_db.lock import database_lock
    from modal_db.store import structure_hash
    if structure is not None and st_hash is None:
        st_hash = structure_hash(structure)
    if isinstance(db_path, Database):  # opened already: checked, not read again
        given_database(scen, db_path, st_hash or structure_hash(scen.structure))
        return db_path, f"database {db_path.path} (given, open)"
    target = Path(db_path) if db_path and create and not Path(db_path).exists() else None
    if db_path and target is None:
        return _resolve_database(scen, db_path, log, st_hash, workers, None, structure)
    with database_lock(target or default_output(scen.path), log):
        return _resolve_database(scen, None, log, st_hash, workers, target, structure)


def given_database(scen, db, st_hash: str) -> None:
    """Check that an opened database (:func:`modal_db.database.open_database`) was built for
    this scenario's structure and loads, as opening its file would.

    Parameters
    ----------
    scen
        The scenario.
    db
        The opened :class:`modal_db.database.Database`.
    st_hash
        The scenario's structure hash (:func:`modal_db.store.structure_hash`).

    Raises
    ------
    DatabaseError
        Naming the database's file: another structure's, or maps of other loads.
    """
    from modal_db.store import loads_hash
    if db.structure_hash != st_hash:
        raise DatabaseError(db.path, f"a database of the structure of {scen.path}",
                            "another structure's (open the one built for this scenario)")
    if str(db.attrs.get("loads_hash")) != loads_hash(scen.loads):
        raise DatabaseError(db.path, f"load maps of the [loads] of {scen.path}",
                            "maps of other loads (rebuild the database)")


def _resolve_database(scen: Scenario, db_path: str | None, log, st_hash: str | None,
                      workers: int | None = None, target: Path | None = None,
                      structure=None):
    from modal_db.build import build_database, default_output
    from modal_db.database import open_database
    if db_path:
        return open_database(db_path, scen, st_hash), f"database {db_path} (given)"
    path = target or default_output(scen.path)
    if path.exists() and _stale_cache(path):
        log(f"rebuilding the cached database {path}: it holds an older model's maps")
        path.unlink()
    if path.exists():
        try:
            return open_database(path, scen, st_hash), f"reused cached database {path}"
        except DatabaseIncomplete:
            log(f"completing the cached database {path} ...")
            build_database(scen, path, workers=workers, progress=True, structure=structure)
            return open_database(path, scen, st_hash), f"completed cached database {path}"
        except DatabaseError as exc:
            raise DatabaseError(path, "a cached database of this structure (delete it, or "
                                "pass --db)", str(exc).split(": ", 1)[-1]) from None
    log(f"building the modal database {path} ...")
    build_database(scen, path, workers=workers, progress=True, structure=structure)
    return open_database(path, scen, st_hash), f"built database {path}"


def _stale_cache(path) -> bool:
    """Whether a cached database was built for another model version (it is ours to rebuild;
    a file given with --db is refused instead, by open_database)."""
    import h5py

    from modal_db.database import model_version
    from modal_db.store import MODEL_VERSION
    try:
        with h5py.File(path, "r") as f:
            return model_version(f) != MODEL_VERSION
    except OSError:
        return False  # not HDF5: open_database says so
