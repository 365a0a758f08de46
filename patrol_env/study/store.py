"""Durable study results: one SQLite file (standard library ``sqlite3``, WAL journal).

Schema (``SCHEMA_VERSION`` 1; see docs/study.md)::

    meta(key PRIMARY KEY, value)                     -- schema_version, created
    studies(name PRIMARY KEY, spec, n_jobs, updated) -- spec = the StudySpec as JSON
    study_jobs(study, job_id, PRIMARY KEY(study, job_id))
    runs(job_id PRIMARY KEY, map, map_id, algorithm, params, seed, config, status, attempts,
         error, started, finished, wall_time, cpu_time, worker, version, summary, <one column
         per scalar
         summary metric: avg_idleness, f_score, consensus_time, ...>)
    series(job_id, kind, data, PRIMARY KEY(job_id, kind))  -- zlib-compressed .npy float32

``runs.status`` is ``done`` or ``failed`` (``error`` then holds the traceback); ``attempts``
counts the executions that reached the database.  Metric columns are added when a summary first
reports them, so new metrics need no migration.  Each finished run is committed at once: a crash
loses at most the runs in flight.

Several processes may write one database at once (two studies, or a study and a resumed copy):
every write is one ``BEGIN IMMEDIATE`` transaction (writers queue on SQLite's lock, waiting up
to ``BUSY_TIMEOUT`` s) that re-reads the column list inside the lock before adding metric
columns, so no writer works from a stale schema.  A path that cannot hold a database (a folder,
a file that is not SQLite, a read-only file) raises :class:`StoreError` naming it.
"""

from __future__ import annotations

import contextlib
import io
import json
import re
import sqlite3
import time
import zlib
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

SCHEMA_VERSION = 1
#: seconds a writer waits for another process's write lock before giving up
BUSY_TIMEOUT = 120.0
FIXED_COLUMNS = (
    "job_id",
    "map",
    "map_id",
    "algorithm",
    "params",
    "seed",
    "config",
    "status",
    "attempts",
    "error",
    "started",
    "finished",
    "wall_time",
    "cpu_time",
    "worker",
    "version",
    "summary",
    "condition",
)
SERIES_KINDS = ("series", "exchanges", "routes", "idleness", "f_score")
_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT);
CREATE TABLE IF NOT EXISTS studies (name TEXT PRIMARY KEY, spec TEXT, n_jobs INTEGER,
                                    updated REAL);
CREATE TABLE IF NOT EXISTS study_jobs (study TEXT, job_id TEXT, PRIMARY KEY (study, job_id));
CREATE TABLE IF NOT EXISTS runs (
    job_id TEXT PRIMARY KEY, map TEXT, map_id TEXT, algorithm TEXT, params TEXT,
    seed INTEGER, config TEXT, status TEXT, attempts INTEGER DEFAULT 0, error TEXT,
    started REAL, finished REAL, wall_time REAL, cpu_time REAL, worker TEXT, version TEXT,
    summary TEXT);
CREATE TABLE IF NOT EXISTS series (job_id TEXT, kind TEXT, data BLOB,
                                   PRIMARY KEY (job_id, kind));
"""


class StoreError(ValueError):
    """A results database that cannot be opened, read or written: names the path and why."""


def _store_error(path: Path, exc: BaseException, doing: str) -> StoreError:
    why = str(exc)
    hint = ""
    if "not a database" in why:
        hint = " (the file exists but is not an SQLite results database)"
    elif "readonly" in why or "read-only" in why or isinstance(exc, PermissionError):
        hint = " (check the permissions of the file and its folder)"
    elif "unable to open" in why:
        hint = " (the folder may not exist or not be writable)"
    return StoreError(f"results database {str(path)!r}: cannot {doing}: {why}{hint}")


def encode_array(a: np.ndarray) -> bytes:
    """A 2-D float32 array as zlib-compressed ``.npy`` bytes (no pickle)."""
    buf = io.BytesIO()
    np.save(buf, np.asarray(a, dtype=np.float32), allow_pickle=False)
    return zlib.compress(buf.getvalue(), 6)


def decode_array(data: bytes) -> np.ndarray:
    """Inverse of :func:`encode_array`."""
    return np.load(io.BytesIO(zlib.decompress(data)), allow_pickle=False)


def _jsonable(v: Any) -> Any:
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return _jsonable(v.tolist())
    if isinstance(v, np.generic):
        return v.item()
    return v


def scalar_metrics(summary: dict[str, Any]) -> dict[str, Any]:
    """The summary's scalar entries (numbers, bools, None) that become SQL columns."""
    out = {}
    for k, v in summary.items():
        if k in FIXED_COLUMNS or not _IDENT.match(k):
            continue
        if isinstance(v, np.generic):
            v = v.item()
        if v is None or isinstance(v, (bool, int, float)):
            out[k] = int(v) if isinstance(v, bool) else v
    return out


class ResultStore:
    """A study database; ``ResultStore(path)`` opens it for writing (created when missing),
    ``ResultStore(path, readonly=True)`` for reading only."""

    def __init__(self, path: str | Path, readonly: bool = False) -> None:
        self.path = Path(path)
        if self.path.is_dir():
            raise StoreError(f"results database {str(self.path)!r} is a folder, not a file")
        if readonly:  # for reports: never creates or alters the file
            if not self.path.is_file():
                raise FileNotFoundError(f"no results database at {str(self.path)!r}")
            try:
                self.db = sqlite3.connect(
                    f"{self.path.resolve().as_uri()}?mode=ro", uri=True, timeout=BUSY_TIMEOUT
                )
                self._columns = self._read_columns()
            except sqlite3.Error as exc:
                raise _store_error(self.path, exc, "read it") from None
            return
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise _store_error(self.path, exc, "create its folder") from None
        try:
            self.db = sqlite3.connect(str(self.path), timeout=BUSY_TIMEOUT, isolation_level=None)
            self._init_schema()
        except sqlite3.Error as exc:
            raise _store_error(self.path, exc, "open it for writing") from None

    def _init_schema(self) -> None:
        """WAL journal and the tables, safe when several processes open a fresh file at once
        (switching to WAL can report "locked" without waiting: retried)."""
        db = self.db
        db.execute(f"PRAGMA busy_timeout = {int(BUSY_TIMEOUT * 1000)}")
        deadline = time.monotonic() + BUSY_TIMEOUT
        while True:
            try:
                db.execute("PRAGMA journal_mode=WAL")
                break
            except sqlite3.OperationalError as exc:
                if (
                    "locked" not in str(exc)
                    and "busy" not in str(exc)
                    or time.monotonic() > deadline
                ):
                    raise
                time.sleep(0.05)
        db.execute("PRAGMA synchronous=NORMAL")
        self._columns: set[str] = set()
        with self._write():
            for stmt in _SCHEMA.split(";"):
                if stmt.strip():
                    db.execute(stmt)
            db.execute(
                "INSERT OR IGNORE INTO meta VALUES ('schema_version', ?)", (str(SCHEMA_VERSION),)
            )
            db.execute("INSERT OR IGNORE INTO meta VALUES ('created', ?)", (str(time.time()),))
            self._ensure_columns(FIXED_COLUMNS)  # databases written by an older version

    def _read_columns(self) -> set[str]:
        return {r[1] for r in self.db.execute("PRAGMA table_info(runs)")}

    @contextlib.contextmanager
    def _write(self):
        """One write transaction holding SQLite's write lock from its start (BEGIN IMMEDIATE:
        other writers wait), committed on success, rolled back on any error."""
        self.db.execute("BEGIN IMMEDIATE")
        try:
            yield
        except BaseException:
            self.db.execute("ROLLBACK")
            raise
        self.db.execute("COMMIT")

    def close(self) -> None:
        """Close the connection (the file stays consistent at any point)."""
        self.db.close()

    def __enter__(self) -> ResultStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---- studies --------------------------------------------------------------------------
    def register_study(self, name: str, spec: dict[str, Any], job_ids: Iterable[str]) -> None:
        """Record the study's definition and which runs belong to it (replacing an older
        definition under the same name; stored runs are kept and reused by id)."""
        ids = list(dict.fromkeys(job_ids))
        try:
            with self._write():
                self.db.execute(
                    "INSERT OR REPLACE INTO studies VALUES (?, ?, ?, ?)",
                    (name, json.dumps(_jsonable(spec), sort_keys=True), len(ids), time.time()),
                )
                self.db.execute("DELETE FROM study_jobs WHERE study = ?", (name,))
                self.db.executemany(
                    "INSERT INTO study_jobs VALUES (?, ?)", [(name, i) for i in ids]
                )
        except sqlite3.Error as exc:
            raise _store_error(self.path, exc, f"register study {name!r}") from None

    def studies(self) -> dict[str, dict[str, Any]]:
        """Stored study definitions by name."""
        return {n: json.loads(s) for n, s in self.db.execute("SELECT name, spec FROM studies")}

    # ---- runs -----------------------------------------------------------------------------
    def statuses(self) -> dict[str, str]:
        """job_id -> status of every stored run."""
        return dict(self.db.execute("SELECT job_id, status FROM runs"))

    def attempts(self, job_id: str) -> int:
        """How many executions of ``job_id`` reached the database (0 when none)."""
        row = self.db.execute("SELECT attempts FROM runs WHERE job_id = ?", (job_id,)).fetchone()
        return int(row[0]) if row else 0

    def _ensure_columns(self, names: Iterable[str]) -> None:
        """Add the missing metric columns; call inside :meth:`_write` (the column list is
        re-read under the write lock, so another process's new columns are seen)."""
        want = list(names)
        if all(n in self._columns for n in want):
            return
        self._columns = self._read_columns()
        for n in want:
            if n not in self._columns:
                self.db.execute(f'ALTER TABLE runs ADD COLUMN "{n}"')
                self._columns.add(n)

    def write(self, job: Any, result: dict[str, Any]) -> None:
        """Store one finished run (``result`` from :func:`patrol_env.study.runner.run_job`)
        with its series, and commit (one transaction; safe with concurrent writers)."""
        summary = result.get("summary") or {}
        metrics = scalar_metrics(summary) if result["status"] == "done" else {}
        row = {
            "job_id": job.job_id,
            "map": job.map,
            "map_id": job.map_id,
            "algorithm": getattr(job, "label", None) or job.algorithm,
            "params": json.dumps(job.params, sort_keys=True),
            "seed": job.seed,
            "config": json.dumps(job.config, sort_keys=True),
            "status": result["status"],
            "attempts": 1,
            "error": result.get("error"),
            "started": result.get("started"),
            "finished": result.get("finished"),
            "wall_time": result.get("wall_time"),
            "cpu_time": result.get("cpu_time"),
            "worker": result.get("worker"),
            "version": result.get("version"),
            "summary": json.dumps(_jsonable(summary), sort_keys=True) if summary else None,
            "condition": getattr(job, "condition", None),
        }
        try:
            with self._write():
                self._ensure_columns(metrics)
                row["attempts"] = self.attempts(job.job_id) + 1
                self.db.execute("DELETE FROM runs WHERE job_id = ?", (job.job_id,))
                self.db.execute("DELETE FROM series WHERE job_id = ?", (job.job_id,))
                cols = {**row, **{k: _jsonable(v) for k, v in metrics.items()}}
                names = ", ".join(f'"{c}"' for c in cols)
                marks = ", ".join("?" for _ in cols)
                self.db.execute(f"INSERT INTO runs ({names}) VALUES ({marks})", list(cols.values()))
                for kind, blob in (result.get("series") or {}).items():
                    self.db.execute("INSERT INTO series VALUES (?, ?, ?)", (job.job_id, kind, blob))
        except sqlite3.Error as exc:
            raise _store_error(self.path, exc, f"store run {job.job_id}") from None

    def series(self, job_id: str, kind: str) -> np.ndarray | None:
        """A stored array of a run (``series`` (t, error, robots in consensus), ``exchanges``
        (t, i, j), ``routes`` (t, robot, vertex), ``idleness`` (t, mean, max instantaneous
        idleness), ``f_score`` (t, F-score of the team's beliefs)), or None when not stored
        (``idleness``, ``f_score``: runs stored before they existed)."""
        row = self.db.execute(
            "SELECT data FROM series WHERE job_id = ? AND kind = ?", (job_id, kind)
        ).fetchone()
        return decode_array(row[0]) if row else None

    def series_kinds(self) -> dict[str, set[str]]:
        """job_id -> the kinds of series stored for it."""
        out: dict[str, set[str]] = {}
        for jid, kind in self.db.execute("SELECT job_id, kind FROM series"):
            out.setdefault(jid, set()).add(kind)
        return out


def load_results(db: str | Path, study: str | None = None, status: str | None = None):
    """One pandas row per run: identity columns, every config field, every scalar metric.

    ``study`` keeps the runs of that study's latest definition; ``status`` ("done" or
    "failed") filters.  Tuple-valued config fields (``start_vertices``) appear as text
    ``"30,0,12"``.
    """
    import pandas as pd

    path = Path(db)
    if not path.is_file():
        raise FileNotFoundError(f"no results database at {str(path)!r}")
    try:
        con = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True, timeout=BUSY_TIMEOUT)
    except sqlite3.Error as exc:
        raise _store_error(path, exc, "read it") from None
    try:
        q, args = "SELECT * FROM runs", []
        if study is not None:
            if con.execute("SELECT 1 FROM studies WHERE name = ?", (study,)).fetchone() is None:
                names = [r[0] for r in con.execute("SELECT name FROM studies")]
                raise ValueError(f"no study {study!r} in {str(path)!r}; stored: {names}")
            q += " WHERE job_id IN (SELECT job_id FROM study_jobs WHERE study = ?)"
            args.append(study)
        df = pd.read_sql_query(q + " ORDER BY seed, algorithm, job_id", con, params=args)
    except (sqlite3.Error, pd.errors.DatabaseError) as exc:
        raise _store_error(path, exc, "read its runs") from None
    finally:
        con.close()
    if status is not None:
        df = df[df["status"] == status].reset_index(drop=True)
    return expand_config(df)


def expand_config(df):
    """Replace the JSON ``config`` column by one column per PatrolConfig field (a field that
    shares its name with a metric becomes ``cfg_<field>``) and
    make the metric columns numeric."""
    import pandas as pd

    if df.empty or "config" not in df:
        return df.drop(columns=["config"], errors="ignore")
    cfgs = [json.loads(c) for c in df["config"]]
    keys = [k for k in cfgs[0] if k != "map"]

    def cell(v: Any) -> Any:
        return ",".join(str(x) for x in v) if isinstance(v, list) else v

    cols = pd.DataFrame(
        {(f"cfg_{k}" if k in df.columns else k): [cell(c.get(k)) for c in cfgs] for k in keys},
        index=df.index,
    )
    head = [c for c in FIXED_COLUMNS if c in df.columns and c not in ("config", "summary")]
    rest = [c for c in df.columns if c not in FIXED_COLUMNS]
    metrics = df[rest].apply(
        lambda col: pd.to_numeric(col, errors="coerce") if col.dtype == object else col
    )
    return pd.concat([df[head], cols, metrics, df[["summary"]]], axis=1)


def export(db: str | Path, out: str | Path, study: str | None = None) -> Path:
    """Write :func:`load_results` to ``out`` (``.csv`` or ``.parquet``, chosen by suffix)."""
    df = load_results(db, study=study)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.suffix == ".csv":
        df.to_csv(out, index=False)
    elif out.suffix in (".parquet", ".pq"):
        df.to_parquet(out, index=False)
    else:
        raise ValueError(f"export {str(out)!r}: use a .csv or .parquet file name")
    return out


def read_table(path: str | Path):
    """Load a CSV or Parquet export (or a database) back into a DataFrame."""
    import pandas as pd

    p = Path(path)
    if p.suffix == ".csv":
        return pd.read_csv(p)
    if p.suffix in (".parquet", ".pq"):
        return pd.read_parquet(p)
    return load_results(p)
