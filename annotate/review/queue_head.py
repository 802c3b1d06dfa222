"""The head of a review queue of millions, read along the store's indexes instead of sorting every row.

:meth:`annotate.review.review_store.ReviewStore.waiting` with a ``limit`` and no scene comes here: the doubt
order walks the ``doubts_order`` index (doubt, scene, object, index) and stops at the limit; the scene-by-scene
order walks ``doubts_scene`` (scene, doubt, ...; made on first use) band by band (:data:`~annotate.review.review_store.DOUBT_BANDS`).
Unscored grasps follow the scored ones in scene, object, index order. The rows are those the full ordered
query gives (tested against it).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol

from annotate.review.statuses import DOUBT_BANDS


class Store(Protocol):
    """What of :class:`~annotate.review.review_store.ReviewStore` these readers use (the store calls them)."""

    SELECT: str
    FROM: str
    UNDECIDED: str
    INDEX_ORDER: str

    def query(self, sql: str, args: Sequence = ()) -> list[Any]: ...

    def count(self, sql: str, args: Sequence = ()) -> int: ...

    def scene_index(self) -> None: ...

    def waiting(self, scene: str | None = None, obj: int | None = None, limit: int | None = None, *,
                by: str = "doubt") -> list[Any]: ...


def by_doubt(store: Store, limit: int, offset: int = 0) -> list[Any]:
    """The first ``limit`` waiting grasps in doubt order, read along the doubt index (a store of millions reads
    only its head); the unscored ones follow the scored, in scene, object, index order, as in :meth:`waiting`."""
    sql = (store.SELECT.replace(store.FROM, "FROM doubts q INDEXED BY doubts_order JOIN grasps g ON g.scene = q.scene AND g.obj = q.obj "
                                "AND g.idx = q.idx")
           + " WHERE " + store.UNDECIDED + " ORDER BY q.doubt DESC, q.scene, q.obj, q.idx LIMIT ? OFFSET ?")
    rows = store.query(sql, (limit, offset))
    if len(rows) < limit:
        scored = offset + len(rows) if rows else store.count(
            "SELECT COUNT(*) FROM doubts q JOIN grasps g ON g.scene = q.scene AND g.obj = q.obj AND g.idx = q.idx WHERE "
            + store.UNDECIDED)
        tail = store.SELECT + " WHERE q.doubt IS NULL AND " + store.UNDECIDED + store.INDEX_ORDER + " LIMIT ? OFFSET ?"
        rows += store.query(tail, (limit - len(rows), max(0, offset - scored)))
    return rows


def by_scene(store: Store, limit: int) -> list[Any]:
    """The first ``limit`` waiting grasps in the scene-by-scene order, band by band along the (scene, doubt) index."""
    store.scene_index()
    out: list[Any] = []
    bounds = (2.0, *DOUBT_BANDS, 0.0)
    for hi, lo in zip(bounds, bounds[1:]):
        if len(out) >= limit:
            return out
        where = f"q.doubt >= {lo} AND q.doubt < {hi}" if lo > 0 else f"q.doubt < {hi}"
        sql = (store.SELECT.replace(store.FROM, "FROM doubts q INDEXED BY doubts_scene JOIN grasps g ON g.scene = q.scene "
                                    "AND g.obj = q.obj AND g.idx = q.idx")
               + " WHERE " + where + " AND " + store.UNDECIDED
               + " ORDER BY q.scene, q.doubt DESC, q.obj, q.idx LIMIT ?")
        out += store.query(sql, (limit - len(out),))
    if len(out) < limit:
        tail = store.SELECT + " WHERE q.doubt IS NULL AND " + store.UNDECIDED + store.INDEX_ORDER + " LIMIT ?"
        out += store.query(tail, (limit - len(out),))
    return out
