"""SQLite catalogue of runs: one row per run, keyed by the hash of its canonical parameters.

Only the driver process writes to the catalogue (workers return results), rows are written
after the run's HDF5 file has been renamed into place, and the key is the primary key — so
a killed study never leaves duplicate rows or a row for a half-written file.
"""

from __future__ import annotations

import contextlib
import json
import sqlite3
import time
from pathlib import Path

from semiflex.errors import InputError, OutputError

SCHEMA = """
CREATE TABLE IF NOT EXISTS runs (
    id TEXT PRIMARY KEY,
    study TEXT NOT NULL,
    point TEXT NOT NULL,
    params TEXT NOT NULL,
    status TEXT NOT NULL CHECK (status IN ('done', 'failed')),
    reason TEXT,
    metrics TEXT,
    wall_s REAL,
    h5 TEXT,
    finished REAL
);
CREATE INDEX IF NOT EXISTS runs_study ON runs (study);
"""


_FULL = {sqlite3.SQLITE_FULL: "the disk is full", sqlite3.SQLITE_IOERR: "input/output error",
         sqlite3.SQLITE_READONLY: "it is read-only", sqlite3.SQLITE_CANTOPEN: "it cannot be opened or created",
         sqlite3.SQLITE_PERM: "permission denied"}
_LOCKED = (sqlite3.SQLITE_BUSY, sqlite3.SQLITE_LOCKED)


def _sqlite_error(path: Path, exc: sqlite3.Error) -> Exception:
    """The SemiflexError for an SQLite failure on the catalogue at ``path``."""
    code = getattr(exc, "sqlite_errorcode", None)
    primary = code & 0xFF if isinstance(code, int) else None
    text = str(exc)
    if primary is None:  # no code (older SQLite bindings): the message says what happened
        low = text.lower()
        primary = (sqlite3.SQLITE_FULL if "disk is full" in low or "disk full" in low
                   else sqlite3.SQLITE_BUSY if "locked" in low
                   else sqlite3.SQLITE_READONLY if "readonly" in low or "read-only" in low
                   else sqlite3.SQLITE_IOERR if "disk i/o" in low else None)
    if primary in _FULL:
        return OutputError(f"cannot write the results catalogue {path}: {_FULL[primary]} ({text}); "
                           f"nothing was recorded, the catalogue is unchanged")
    if primary in _LOCKED:
        return InputError(f"the results catalogue {path} is locked by another process (another "
                          f"`semiflex study run` on the same results folder?) ({text}); try again when it is done")
    return InputError(f"{path} is not a usable semiflex results catalogue ({text}); "
                      f"move it away to start a new one")


class Catalogue:
    """A results catalogue at ``path`` (created if missing). A file that is not a catalogue
    (not SQLite, corrupt, another schema, rows that are not JSON) or one locked by another
    process raises InputError naming it; a disk-full, read-only or I/O failure raises
    OutputError (:func:`_sqlite_error`). No sqlite3 exception leaves this class."""

    def __init__(self, path: str | Path, *, timeout: float = 60.0):
        """``timeout``: seconds to wait for another process's lock before InputError."""
        self.path = Path(path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputError(f"cannot create the folder of the catalogue {self.path}: "
                              f"{exc.strerror or exc}") from None
        self._con = None
        with self._checked():
            try:
                self._con = sqlite3.connect(str(self.path), timeout=timeout)
                self._con.execute("PRAGMA journal_mode=WAL")
                self._con.executescript(SCHEMA)
                self._con.commit()
                self._con.execute("SELECT id, study, point, params, status, reason, metrics, wall_s, h5, "
                                  "finished FROM runs LIMIT 0")
            except BaseException:
                if self._con is not None:
                    self._con.close()
                    self._con = None
                raise

    @contextlib.contextmanager
    def _checked(self):
        """Every SQLite failure as one error naming the catalogue: disk full, read-only or
        I/O error → OutputError (nothing was recorded; a transaction is all or nothing);
        locked by another process → InputError; anything else (not SQLite, corrupt, another
        schema, rows that are not JSON) → InputError "not a usable catalogue"."""
        try:
            yield
        except sqlite3.Error as exc:
            raise _sqlite_error(self.path, exc) from None
        except (json.JSONDecodeError, TypeError) as exc:
            raise InputError(f"{self.path} is not a usable semiflex results catalogue ({exc}); "
                             f"move it away to start a new one") from None

    def close(self) -> None:
        if self._con is not None:
            with self._checked():
                self._con.close()
            self._con = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def record(self, run_id: str, study: str, point: dict, params: dict, status: str, *,
               reason: str | None = None, metrics: dict | None = None, wall_s: float | None = None,
               h5: str | None = None) -> None:
        with self._checked(), self._con:
            self._con.execute(
                "INSERT OR REPLACE INTO runs VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (run_id, study, json.dumps(point, sort_keys=True), json.dumps(params, sort_keys=True), status,
                 reason, json.dumps(metrics or {}, sort_keys=True), wall_s, h5, time.time()))

    def finished_ids(self, study: str | None = None) -> set[str]:
        q = "SELECT id, status, h5 FROM runs" + (" WHERE study = ?" if study else "")
        with self._checked():
            rows = self._con.execute(q, (study,) if study else ()).fetchall()
        done = set()
        for rid, status, h5 in rows:
            if status == "failed" or (h5 and Path(h5).exists()):
                done.add(rid)
        return done

    def rows(self, study: str | None = None) -> list[dict]:
        q = "SELECT id, study, point, params, status, reason, metrics, wall_s, h5, finished FROM runs"
        q += (" WHERE study = ? ORDER BY id" if study else " ORDER BY id")
        out = []
        with self._checked():
            for r in self._con.execute(q, (study,) if study else ()).fetchall():
                out.append({"id": r[0], "study": r[1], "point": json.loads(r[2]), "params": json.loads(r[3]),
                            "status": r[4], "reason": r[5], "metrics": json.loads(r[6] or "{}"),
                            "wall_s": r[7], "h5": r[8], "finished": r[9]})
        return out

    def dataframe(self, study: str | None = None):
        """Rows as a pandas DataFrame: id, status, reason, wall_s, h5, finished (Unix time), code (the
        study code identity that computed the run, from its provenance; None for rows written
        before failed runs recorded it), point.* and metric columns."""
        import pandas as pd

        recs = []
        for r in self.rows(study):
            prov = r["metrics"].get("provenance")
            rec = {"id": r["id"], "study": r["study"], "status": r["status"], "reason": r["reason"],
                   "wall_s": r["wall_s"], "h5": r["h5"], "finished": r["finished"],
                   "code": prov.get("study_code_sha256") if isinstance(prov, dict) else None}
            rec.update({f"point.{k}": v for k, v in r["point"].items()})
            rec.update({k: v for k, v in r["metrics"].items() if not isinstance(v, (dict, list))})
            rec["_arrays"] = {k: v for k, v in r["metrics"].items() if isinstance(v, list)}
            recs.append(rec)
        return pd.DataFrame.from_records(recs)
