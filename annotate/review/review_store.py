"""The review store: every lifted grasp, the machine's verdict, and each person's decision (SQLite, WAL).

Tables:

* ``grasps``: one row per lifted grasp (scene, object, index) with its pose (16 float64, the exact
  bytes exported later), width, and the machine's status ``auto_ok`` or ``auto_rejected`` with
  its reason (``collision``, ``misses_object``, ``too_wide``, ``no_depth``).
* ``doubts``: per lifted grasp, the doubt score (P(label wrong), :mod:`annotate.doubt.doubt`), its parts
  and the reasons in words, written in the same transaction as the grasp (a store of schema 1,
  from before doubts, gains the empty table when opened).
* ``decisions``: an append-only log of ``accepted`` / ``rejected`` by a reviewer at a time. Undo
  appends nothing: it marks that reviewer's latest live decision ``undone``. A grasp's status is its
  latest live decision, else its machine status.

Every decision is its own committed transaction, so closing the browser or killing the process
loses nothing. Concurrency is optimistic: a decision names the decision id the reviewer saw
(``expected``); when someone else decided that grasp since, :class:`ReviewConflict` says who and
when instead of silently overwriting.
"""

from __future__ import annotations

import itertools
import json
import os
import sqlite3
import threading
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from annotate.doubt.doubt import Doubt
from annotate.review import queue_head, store_totals
from model.errors import LGrasp6DError

STORE_NAME = "review.sqlite"
from annotate.review.statuses import (ACCEPTED, AUTO_OK, AUTO_REJECTED, DECISIONS, DOUBT_BANDS, EXPECTED_WRONG,  # noqa: F401
                                      REJECTED, SORT_KEY, UNSCORED_ERRORS, UNSCORED_SORT)

SCHEMA_VERSION = 3  # 3: store-wide counts kept in meta (an older writer would not keep them up to date)
READABLE_SCHEMAS = (1, 2, 3)  # 1: before doubts; upgraded in place by adding the table

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS grasps (
    scene TEXT NOT NULL, obj INTEGER NOT NULL, idx INTEGER NOT NULL,
    auto TEXT NOT NULL CHECK (auto IN ('auto_ok', 'auto_rejected')),
    reason TEXT,
    pose BLOB NOT NULL, width REAL NOT NULL,
    PRIMARY KEY (scene, obj, idx)
);
CREATE TABLE IF NOT EXISTS doubts (
    scene TEXT NOT NULL, obj INTEGER NOT NULL, idx INTEGER NOT NULL,
    doubt REAL NOT NULL, parts TEXT NOT NULL, reasons TEXT NOT NULL,
    PRIMARY KEY (scene, obj, idx),
    FOREIGN KEY (scene, obj, idx) REFERENCES grasps (scene, obj, idx) ON DELETE CASCADE
);
CREATE INDEX IF NOT EXISTS doubts_order ON doubts (doubt DESC, scene, obj, idx);
CREATE TABLE IF NOT EXISTS decisions (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    scene TEXT NOT NULL, obj INTEGER NOT NULL, idx INTEGER NOT NULL,
    status TEXT NOT NULL CHECK (status IN ('accepted', 'rejected')),
    reviewer TEXT NOT NULL, at REAL NOT NULL,
    undone INTEGER NOT NULL DEFAULT 0,
    FOREIGN KEY (scene, obj, idx) REFERENCES grasps (scene, obj, idx)
);
CREATE INDEX IF NOT EXISTS decisions_grasp ON decisions (scene, obj, idx, undone);
CREATE INDEX IF NOT EXISTS decisions_reviewer ON decisions (reviewer, undone);
"""


class ReviewError(LGrasp6DError):
    """A bad request to the review store (unknown grasp, bad status, nothing to undo)."""


class ReviewConflict(ReviewError):
    """Someone else decided this grasp after the reviewer last saw it."""


@dataclass(frozen=True)
class GraspReview:
    """One grasp as a reviewer sees it: machine verdict, current status, the decision behind it."""

    scene: str
    obj: int
    idx: int
    auto: str
    reason: str | None
    pose: np.ndarray
    width: float
    status: str  # auto_ok | auto_rejected | accepted | rejected
    decision_id: int | None  # the live decision behind ``status`` (None: the machine's)
    reviewer: str | None
    at: float | None
    doubt: float | None = None  # P(label wrong); None in a store lifted before doubts
    reasons: tuple[str, ...] = ()
    parts: dict[str, float] | None = None


def doubt_rows(doubts: Sequence[Doubt]) -> list[tuple[float, str, str]]:
    """Doubts as the store keeps them: ``(doubt, parts JSON, reasons JSON)`` per grasp."""
    return [(float(d.doubt), json.dumps(d.parts, sort_keys=True), json.dumps(list(d.reasons))) for d in doubts]


def default_store_path(dataset: str | os.PathLike) -> Path:
    """The store beside the lifted dataset: ``DATASET/review.sqlite``."""
    return Path(dataset) / STORE_NAME


def open_store(dataset: str | os.PathLike, store: str | os.PathLike | None = None) -> "ReviewStore | None":
    """The store named by ``store`` (it must exist), else ``DATASET/review.sqlite`` when there is one, else None."""
    if store is not None:
        return ReviewStore(store)
    path = default_store_path(dataset)
    return ReviewStore(path) if path.is_file() else None


MEMORY = ":memory:"
_memory_ids = itertools.count()


class ReviewStore:
    """A connection per thread to one SQLite file; safe to share between viewer tabs and processes.

    ``ReviewStore(":memory:")`` (:meth:`in_memory`) is a scratch store in this process, shared by its
    threads while the object lives: a measurement decides grasps there without touching a real store.
    """

    def __init__(self, path: str | os.PathLike, *, create: bool = False) -> None:
        self.path = Path(path)
        self._uri = None
        if str(path) == MEMORY:
            self._uri = f"file:lgrasp6d-review-{os.getpid()}-{next(_memory_ids)}?mode=memory&cache=shared"
        elif not create and not self.path.is_file():
            raise ReviewError(f"no review store at {self.path} (run `lgrasp6d lift` first, or pass --store)")
        elif create:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        self._local = threading.local()
        con = self._con()
        self._keeper = con if self._uri else None  # an in-memory database lives while one connection to it is open
        with con:
            con.executescript(_SCHEMA)
            con.execute("INSERT OR IGNORE INTO meta VALUES ('schema', ?)", (str(SCHEMA_VERSION),))
        version = con.execute("SELECT value FROM meta WHERE key = 'schema'").fetchone()[0]
        if int(version) not in READABLE_SCHEMAS:
            raise ReviewError(f"{self.path} has review-store schema {version}; this version reads {READABLE_SCHEMAS}")
        if int(version) != SCHEMA_VERSION:
            with con:
                con.execute("UPDATE meta SET value = ? WHERE key = 'schema'", (str(SCHEMA_VERSION),))

    def _con(self) -> sqlite3.Connection:
        con = getattr(self._local, "con", None)
        if con is None:
            try:
                if self._uri is not None:
                    con = sqlite3.connect(self._uri, uri=True, timeout=30.0, isolation_level=None)
                else:
                    con = sqlite3.connect(self.path, timeout=30.0, isolation_level=None)
                con.execute("PRAGMA journal_mode=WAL")
                con.execute("PRAGMA synchronous=NORMAL")  # WAL + NORMAL: committed data survives a process kill
                con.execute("PRAGMA foreign_keys=ON")
            except sqlite3.DatabaseError as exc:
                raise ReviewError(f"{self.path} is not a review store ({exc})") from None
            self._local.con = con
        return con

    def close(self) -> None:
        con = getattr(self._local, "con", None)
        if con is not None and con is not self._keeper:
            con.close()
        self._local.con = None

    @classmethod
    def in_memory(cls) -> ReviewStore:
        """An empty scratch store in this process's memory."""
        return cls(MEMORY, create=True)

    def scratch_copy(self) -> ReviewStore:
        """An in-memory copy of this store (grasps, doubts, decisions) to decide in freely; this store is not changed."""
        copy = ReviewStore.in_memory()
        self._con().backup(copy._con())
        return copy

    # ----------------------------------------------------------------------- machine verdicts
    def put_lifted(self, scene: str, obj: int, poses: np.ndarray, widths: np.ndarray, reasons: Sequence[str | None],
                   doubts: Sequence[Doubt] | None = None) -> None:
        """Record (or re-record, on a re-lift) every lifted grasp of one object and its doubts; decisions are kept."""
        self.put_objects(scene, [(obj, poses, widths, reasons, None if doubts is None else doubt_rows(doubts))])

    def put_objects(self, scene: str, objects: Sequence[tuple[int, np.ndarray, np.ndarray, Sequence[str | None],
                                                            Sequence[tuple[float, str, str]] | None]]) -> None:
        """:meth:`put_lifted` for several objects of one scene in one transaction; each object's doubts come as
        :func:`doubt_rows` made them (a worker process serialises them, the writer only stores)."""
        con = self._con()
        with con:
            con.execute("BEGIN IMMEDIATE")
            totals = store_totals.read(con)
            for obj, poses, widths, reasons, doubts in objects:
                obj = int(obj)
                rows = [(scene, obj, k, AUTO_OK if reason is None else AUTO_REJECTED, reason, pose.tobytes(), float(width))
                        for k, (pose, width, reason) in enumerate(zip(np.ascontiguousarray(poses, np.float64), widths, reasons))]
                lost = [r[0] for r in con.execute("SELECT DISTINCT idx FROM decisions WHERE scene = ? AND obj = ? AND idx >= ? "
                                                  "ORDER BY idx", (scene, obj, len(rows)))]
                if lost:  # nothing of this call is written: decisions are never dropped
                    raise ReviewError(f"{scene} object {obj} now has {len(rows)} grasps, but grasps {lost} beyond them were "
                                      "decided; their decisions are kept and this object is not rewritten")
                store_totals.count_object(con, totals, scene, obj, -1)
                con.execute("DELETE FROM grasps WHERE scene = ? AND obj = ? AND idx >= ?", (scene, obj, len(rows)))
                con.executemany(
                    "INSERT INTO grasps VALUES (?, ?, ?, ?, ?, ?, ?) ON CONFLICT (scene, obj, idx) DO UPDATE SET "
                    "auto = excluded.auto, reason = excluded.reason, pose = excluded.pose, width = excluded.width",
                    rows,
                )
                con.execute("DELETE FROM doubts WHERE scene = ? AND obj = ?", (scene, obj))
                if doubts is not None:
                    con.executemany("INSERT INTO doubts VALUES (?, ?, ?, ?, ?, ?)",
                                    [(scene, obj, k, *d) for k, d in enumerate(doubts)])
                store_totals.count_object(con, totals, scene, obj, +1)
            store_totals.keep(con, totals)

    def totals(self) -> dict[str, float]:
        """Grasps per machine status and the auto_ok grasps' summed doubt, the whole store (kept, not counted:
        :mod:`annotate.review.store_totals`)."""
        return store_totals.read(self._con())

    def set_meta(self, key: str, value: str) -> None:
        """Keep ``value`` under ``key`` in the store's own table (an import's record of what it has done)."""
        con = self._con()
        with con:
            con.execute("INSERT INTO meta VALUES (?, ?) ON CONFLICT (key) DO UPDATE SET value = excluded.value", (key, value))

    def get_meta(self, key: str) -> str | None:
        row = self._con().execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        return None if row is None else row[0]

    # ------------------------------------------------------------------------------- reading
    _SELECT = """
        SELECT g.scene, g.obj, g.idx, g.auto, g.reason, g.pose, g.width, d.status, d.id, d.reviewer, d.at,
               q.doubt, q.reasons, q.parts
        FROM grasps g LEFT JOIN doubts q ON q.scene = g.scene AND q.obj = g.obj AND q.idx = g.idx
        LEFT JOIN decisions d ON d.id = (
            SELECT id FROM decisions WHERE scene = g.scene AND obj = g.obj AND idx = g.idx AND undone = 0
            ORDER BY id DESC LIMIT 1)
    """

    _FROM = "FROM grasps g LEFT JOIN doubts q ON q.scene = g.scene AND q.obj = g.obj AND q.idx = g.idx"
    assert _FROM in _SELECT

    SELECT, FROM = _SELECT, _FROM  # the query parts a companion reader (annotate.review.queue_head) builds on

    def query(self, sql: str, args: Sequence = ()) -> list[GraspReview]:
        """Rows of a query built on :attr:`SELECT` as grasps."""
        return [self._row(r) for r in self._con().execute(sql, args)]

    def count(self, sql: str, args: Sequence = ()) -> int:
        return int(self._con().execute(sql, args).fetchone()[0])

    def scene_index(self) -> None:
        """The (scene, doubt) index of the scene-by-scene order, made when first asked for (imports do not pay for it)."""
        self._con().execute("CREATE INDEX IF NOT EXISTS doubts_scene ON doubts (scene, doubt DESC, obj, idx)")

    @staticmethod
    def _row(r: tuple) -> GraspReview:
        scene, obj, idx, auto, reason, pose, width, status, did, who, at, doubt, why, parts = r
        return GraspReview(
            scene, obj, idx, auto, reason, np.frombuffer(pose, np.float64).reshape(4, 4).copy(), width,
            status or auto, did, who, at, doubt, tuple(json.loads(why)) if why else (),
            json.loads(parts) if parts else None,
        )

    @staticmethod
    def _where(scene: str | None, obj: int | None, extra: list[str]) -> tuple[str, list]:
        """A ``WHERE`` clause for ``extra`` conditions and the scene / object asked for, and its arguments."""
        where, args = list(extra), []
        if scene is not None:
            where.append("g.scene = ?")
            args.append(scene)
        if obj is not None:
            where.append("g.obj = ?")
            args.append(int(obj))
        return (" WHERE " + " AND ".join(where) if where else ""), args

    def grasps(self, scene: str | None = None, obj: int | None = None) -> list[GraspReview]:
        """Grasps with their current status, ordered by scene, object, index."""
        where, args = self._where(scene, obj, [])
        return [self._row(r) for r in self._con().execute(self._SELECT + where + " ORDER BY g.scene, g.obj, g.idx", args)]

    _UNDECIDED = ("g.auto = 'auto_ok'", "NOT EXISTS (SELECT 1 FROM decisions x WHERE x.scene = g.scene AND x.obj = g.obj "
                  "AND x.idx = g.idx AND x.undone = 0)")

    _DOUBT_ORDER = f" ORDER BY {SORT_KEY} DESC, g.scene, g.obj, g.idx"
    _INDEX_ORDER = " ORDER BY g.scene, g.obj, g.idx"
    UNDECIDED, INDEX_ORDER = " AND ".join(_UNDECIDED), _INDEX_ORDER
    # scene by scene within bands of doubt: every scene's grasps of the top band, then of the next band, ...; within a
    # scene most doubtful first. Near the doubt order's yield, with a scene switch per scene and band instead of per grasp.
    _BAND = ("CASE WHEN q.doubt IS NULL THEN -1 " + " ".join(f"WHEN q.doubt >= {lo} THEN {len(DOUBT_BANDS) - k}"
                                                            for k, lo in enumerate(DOUBT_BANDS)) + " ELSE 0 END")
    _SCENE_ORDER = f" ORDER BY {_BAND} DESC, g.scene, {SORT_KEY} DESC, g.obj, g.idx"
    ORDERS = ("doubt", "scene", "index")

    def waiting(self, scene: str | None = None, obj: int | None = None, limit: int | None = None, *,
                by: str = "doubt") -> list[GraspReview]:
        """The grasps nobody decided that the filters passed, most doubtful first (no score: last), ties by
        scene, object, index; at most ``limit`` of them, so a queue over millions of grasps reads only its head.

        ``by="scene"``: scene by scene within bands of doubt (:data:`DOUBT_BANDS`: every scene's grasps of doubt
        0.9 and more, scene after scene, then those of 0.5 to 0.9, ...), each scene's most doubtful first: a reviewer
        switches scenes once per scene and band instead of at nearly every grasp. ``by="index"``: in scene, object, index
        order (the order before doubts, for comparisons).
        """
        if by not in self.ORDERS:
            raise ReviewError(f"a queue is ordered by {', '.join(map(repr, self.ORDERS))}, not {by!r}")
        limit = None if limit is None else max(0, int(limit))
        if scene is None and obj is None and limit is not None and by != "index":
            return (queue_head.by_doubt if by == "doubt" else queue_head.by_scene)(self, int(limit))
        where, args = self._where(scene, obj, list(self._UNDECIDED))
        order = {"doubt": self._DOUBT_ORDER, "scene": self._SCENE_ORDER, "index": self._INDEX_ORDER}[by]
        sql = self._SELECT + where + order
        if limit is not None:
            sql += " LIMIT ?"
            args.append(int(limit))
        return [self._row(r) for r in self._con().execute(sql, args)]

    def with_status(self, status: str, scene: str | None = None) -> list[GraspReview]:
        """The grasps whose current status is ``status`` (a decision's, else the machine's), in the queue's doubt order."""
        where, args = self._where(scene, None, ["COALESCE(d.status, g.auto) = ?"])
        return [self._row(r) for r in self._con().execute(self._SELECT + where + self._DOUBT_ORDER, [status, *args])]

    def expected_errors(self, scene: str | None = None, obj: int | None = None) -> tuple[int, float]:
        """How many grasps wait (see :meth:`waiting`) and the sum of their doubts (an unscored one counts 0.5)."""
        if scene is None and obj is None:  # the kept totals less the decided auto_ok grasps
            totals = self.totals()
            n, total = int(totals[AUTO_OK]), float(totals["doubt"])
            for auto, _, doubt in self._con().execute(store_totals.LIVE):
                if auto == AUTO_OK:
                    n, total = n - 1, total - doubt
            return n, max(total, 0.0)
        where, args = self._where(scene, obj, list(self._UNDECIDED))
        sql = f"SELECT COUNT(*), TOTAL({EXPECTED_WRONG}) FROM grasps g LEFT JOIN doubts q ON q.scene = g.scene " \
              "AND q.obj = g.obj AND q.idx = g.idx" + where
        n, total = self._con().execute(sql, args).fetchone()
        return int(n), float(total)

    def grasp(self, scene: str, obj: int, idx: int) -> GraspReview:
        rows = self._con().execute(self._SELECT + " WHERE g.scene = ? AND g.obj = ? AND g.idx = ?", (scene, int(obj), int(idx))).fetchall()
        if not rows:
            raise ReviewError(f"no lifted grasp {scene} object {obj} index {idx} in {self.path}")
        return self._row(rows[0])

    def objects(self, scene: str) -> list[int]:
        """The objects of ``scene`` with lifted grasps."""
        return [r[0] for r in self._con().execute("SELECT DISTINCT obj FROM grasps WHERE scene = ? ORDER BY obj", (scene,))]

    def scenes(self, scored: bool = False) -> list[str]:
        """Scenes with lifted grasps (``scored``: only those whose grasps have doubt scores)."""
        table = "doubts" if scored else "grasps"
        return [r[0] for r in self._con().execute(f"SELECT DISTINCT scene FROM {table} ORDER BY scene")]

    def progress(self, scene: str | None = None) -> dict[str, int]:
        """Counts by current status (and ``total``, ``reviewed``) for one scene or the whole store."""
        counts = {AUTO_OK: 0, AUTO_REJECTED: 0, ACCEPTED: 0, REJECTED: 0}
        if scene is None:  # the kept machine counts, corrected by the live decisions
            totals = self.totals()
            counts[AUTO_OK], counts[AUTO_REJECTED] = int(totals[AUTO_OK]), int(totals[AUTO_REJECTED])
            for auto, status, _ in self._con().execute(store_totals.LIVE):
                counts[auto] -= 1
                counts[status] += 1
            counts["total"] = sum(counts.values())
            counts["reviewed"] = counts[ACCEPTED] + counts[REJECTED]
            return counts
        sql = """
            SELECT COALESCE((SELECT status FROM decisions WHERE scene = g.scene AND obj = g.obj AND idx = g.idx
                             AND undone = 0 ORDER BY id DESC LIMIT 1), g.auto), COUNT(*)
            FROM grasps g""" + (" WHERE g.scene = ?" if scene is not None else "") + " GROUP BY 1"
        for status, n in self._con().execute(sql, [] if scene is None else [scene]):
            counts[status] += n
        counts["total"] = sum(counts.values())
        counts["reviewed"] = counts[ACCEPTED] + counts[REJECTED]
        return counts

    # ------------------------------------------------------------------------------ deciding
    def decide(
        self,
        scene: str,
        obj: int,
        indices: Iterable[int],
        status: str,
        reviewer: str,
        *,
        expected: dict[int, int | None] | None = None,
        at: float | None = None,
    ) -> list[int]:
        """Record ``status`` for grasps ``indices`` of one object, committed at once; the new decision ids.

        ``expected`` maps index -> the decision id the reviewer saw (None: none); any grasp decided by
        someone else since raises :class:`ReviewConflict` and nothing of this call is recorded. ``at``: when it was
        decided (default now; an import restoring an export's decisions keeps their times).
        """
        if status not in DECISIONS:
            raise ReviewError(f"a decision is 'accepted' or 'rejected', not {status!r}")
        reviewer = (reviewer or "").strip()
        if not reviewer:
            raise ReviewError("a decision needs a reviewer name")
        indices = [int(i) for i in indices]
        con = self._con()
        ids = []
        with con:
            con.execute("BEGIN IMMEDIATE")  # the check and the write see the same state
            for i in indices:
                current = self.grasp(scene, obj, i)
                if expected is not None and i in expected and current.decision_id != expected[i]:
                    who = f"{current.reviewer} at {time.strftime('%H:%M:%S', time.localtime(current.at))}" if current.at else "an undo"
                    raise ReviewConflict(
                        f"grasp {i} of {scene} object {obj} was changed to {current.status} by {who} since you loaded it; reload"
                    )
                cur = con.execute(
                    "INSERT INTO decisions (scene, obj, idx, status, reviewer, at) VALUES (?, ?, ?, ?, ?, ?)",
                    (scene, int(obj), i, status, reviewer, time.time() if at is None else float(at)),
                )
                ids.append(cur.lastrowid)
        return ids

    def undo(self, reviewer: str, scene: str | None = None) -> GraspReview:
        """Take back ``reviewer``'s latest live decision (in ``scene``, if given); the grasp as it is now."""
        con = self._con()
        with con:
            con.execute("BEGIN IMMEDIATE")
            sql = "SELECT id, scene, obj, idx FROM decisions WHERE reviewer = ? AND undone = 0"
            args: list = [reviewer]
            if scene is not None:
                sql += " AND scene = ?"
                args.append(scene)
            row = con.execute(sql + " ORDER BY id DESC LIMIT 1", args).fetchone()
            if row is None:
                raise ReviewError(f"nothing of {reviewer!r} to undo")
            con.execute("UPDATE decisions SET undone = 1 WHERE id = ?", (row[0],))
        return self.grasp(row[1], row[2], row[3])

    def ever_decided(self, scene: str, obj: int, idx: int) -> bool:
        """Whether anyone ever decided this grasp (an undone decision counts: the undo was a decision too)."""
        return self._con().execute("SELECT 1 FROM decisions WHERE scene = ? AND obj = ? AND idx = ? LIMIT 1",
                                   (scene, int(obj), int(idx))).fetchone() is not None

    def history(self) -> list[dict]:
        """Every decision, undone ones included, oldest first."""
        cols = ("id", "scene", "obj", "idx", "status", "reviewer", "at", "undone")
        return [dict(zip(cols, r)) for r in self._con().execute(f"SELECT {', '.join(cols)} FROM decisions ORDER BY id")]
