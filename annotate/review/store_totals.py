"""The review store's kept counts: grasps per machine status and the auto_ok grasps' summed doubt, store-wide.

A store of millions of grasps must answer "how many wait, how many wrong labels are expected" without
reading every row. The writer (:meth:`annotate.review.review_store.ReviewStore.put_objects`) keeps these
counts in the store's ``meta`` table, in the same transaction as the grasps (an object's old rows are
subtracted, its new ones added); decisions are few and are read live (:data:`LIVE`). A store from
before the counts is counted once, when first asked.
"""

from __future__ import annotations

import json
import sqlite3

from annotate.review.statuses import AUTO_OK, AUTO_REJECTED, EXPECTED_WRONG

_OBJECT = (f"SELECT g.auto, COUNT(*), TOTAL({EXPECTED_WRONG}) FROM grasps g LEFT JOIN doubts q "
           "ON q.scene = g.scene AND q.obj = g.obj AND q.idx = g.idx")

# the live decision of each decided grasp, with its machine status and doubt: what store-wide counts correct for
LIVE = (f"SELECT g.auto, d.status, {EXPECTED_WRONG} FROM decisions d "
        "JOIN grasps g ON g.scene = d.scene AND g.obj = d.obj AND g.idx = d.idx "
        "LEFT JOIN doubts q ON q.scene = d.scene AND q.obj = d.obj AND q.idx = d.idx "
        "WHERE d.undone = 0 AND d.id = (SELECT MAX(x.id) FROM decisions x WHERE x.scene = d.scene AND x.obj = d.obj "
        "AND x.idx = d.idx AND x.undone = 0)")


def read(con: sqlite3.Connection) -> dict[str, float]:
    """The kept counts, or (a store from before them) counted now from every row and kept."""
    row = con.execute("SELECT value FROM meta WHERE key = 'totals'").fetchone()
    if row is not None:
        return json.loads(row[0])
    totals = {AUTO_OK: 0, AUTO_REJECTED: 0, "doubt": 0.0}
    for auto, n, doubt in con.execute(_OBJECT + " GROUP BY g.auto"):
        totals[auto] += n
        totals["doubt"] += doubt if auto == AUTO_OK else 0.0
    # kept at once: on its own (the store's connections autocommit) or with the writer's transaction that asked
    con.execute("INSERT OR IGNORE INTO meta VALUES ('totals', ?)", (json.dumps(totals),))
    return totals


def count_object(con: sqlite3.Connection, totals: dict, scene: str, obj: int, sign: int) -> None:
    """Add (``sign`` +1) or take away (-1) one object's rows as they stand in the store."""
    for auto, n, doubt in con.execute(_OBJECT + " WHERE g.scene = ? AND g.obj = ? GROUP BY g.auto", (scene, int(obj))):
        totals[auto] += sign * n
        if auto == AUTO_OK:
            totals["doubt"] += sign * doubt


def keep(con: sqlite3.Connection, totals: dict) -> None:
    """Write the counts back (inside the writer's transaction)."""
    con.execute("INSERT INTO meta VALUES ('totals', ?) ON CONFLICT (key) DO UPDATE SET value = excluded.value",
                (json.dumps(totals),))
