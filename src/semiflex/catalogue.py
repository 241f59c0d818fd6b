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

from semiflex.errors import InputError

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


class Catalogue:
    """A results catalogue at ``path`` (created if missing). A file that is not a catalogue
    (not SQLite, another schema, rows that are not JSON) raises InputError naming it."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with self._checked():
            self._con = sqlite3.connect(str(self.path), timeout=60)
            self._con.execute("PRAGMA journal_mode=WAL")
            self._con.executescript(SCHEMA)
            self._con.commit()
            self._con.execute("SELECT id, study, point, params, status, reason, metrics, wall_s, h5, finished "
                              "FROM runs LIMIT 0")

    @contextlib.contextmanager
    def _checked(self):
        try:
            yield
        except (sqlite3.DatabaseError, json.JSONDecodeError, TypeError) as exc:
            raise InputError(f"{self.path} is not a usable semiflex results catalogue ({exc}); "
                             f"move it away to start a new one") from None

    def close(self) -> None:
        self._con.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def record(self, run_id: str, study: str, point: dict, params: dict, status: str, *,
               reason: str | None = None, metrics: dict | None = None, wall_s: float | None = None,
               h5: str | None = None) -> None:
        with self._con:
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
        """Rows as a pandas DataFrame: id, status, reason, wall_s, point.* and metric columns."""
        import pandas as pd

        recs = []
        for r in self.rows(study):
            rec = {"id": r["id"], "study": r["study"], "status": r["status"], "reason": r["reason"],
                   "wall_s": r["wall_s"]}
            rec.update({f"point.{k}": v for k, v in r["point"].items()})
            rec.update({k: v for k, v in r["metrics"].items() if not isinstance(v, (dict, list))})
            rec["_arrays"] = {k: v for k, v in r["metrics"].items() if isinstance(v, list)}
            recs.append(rec)
        return pd.DataFrame.from_records(recs)
