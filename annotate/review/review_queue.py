"""The review queue: the grasps still waiting for a person, most doubtful first, and the errors they may hold.

A grasp waits when the filters passed it (``auto_ok``) and nobody decided it yet; what the
filters rejected is already out of an export. The order is by doubt (:mod:`annotate.doubt.doubt`,
highest first), ties by scene, object and index, so the viewer's Annotate panel, the API and
``lgrasp6d review --queue`` show the same queue. Doubt is P(label wrong), so the doubts of the
waiting grasps add up to the errors expected among them. Both rules are the store's SQL
(:meth:`~annotate.review.review_store.ReviewStore.waiting`, ``expected_errors``); this module reads them.
"""

from __future__ import annotations

from dataclasses import dataclass

from annotate.review.review_store import ReviewStore

ACCEPT_REST_BELOW = 0.01  # expected share of wrong labels under which "accept the rest of this object" is offered


@dataclass(frozen=True)
class QueueEntry:
    """One waiting grasp; ``row`` is its source rectangle's row in ``grasp_label_positive/{scene}_{object}.pt``."""

    scene: str
    obj: int
    idx: int
    doubt: float | None  # None: the grasp has no doubt score (sorted last)
    reasons: tuple[str, ...]

    @property
    def row(self) -> int:
        return self.idx  # lifting keeps one grasp per rectangle row, in row order

    def to_json(self) -> dict:
        return {"scene": self.scene, "object": self.obj, "grasp": self.idx, "row": self.row,
                "doubt": None if self.doubt is None else round(self.doubt, 6), "reasons": list(self.reasons)}


def review_queue(store: ReviewStore, scene: str | None = None, obj: int | None = None,
                 limit: int | None = None, by: str = "doubt") -> list[QueueEntry]:
    """The waiting grasps of the store (or one scene, one object), most doubtful first (``by="scene"``: scene by
    scene, :meth:`ReviewStore.waiting`)."""
    rows = store.waiting(scene, obj, None if limit is None else max(0, int(limit)), by=by)
    return [QueueEntry(g.scene, g.obj, g.idx, None if g.doubt is None else float(g.doubt), g.reasons) for g in rows]


@dataclass(frozen=True)
class ErrorsLeft:
    """The waiting grasps of some scope and the wrong labels expected among them."""

    waiting: int
    expected: float

    @property
    def share(self) -> float:
        return self.expected / self.waiting if self.waiting else 0.0

    @property
    def accept_rest_ok(self) -> bool:
        return self.waiting > 0 and self.share < ACCEPT_REST_BELOW


def store_errors_left(store: ReviewStore, scene: str | None = None, obj: int | None = None) -> ErrorsLeft:
    """The grasps waiting in the store (or one scene, one object) and the sum of their doubts (unscored: 0.5 each), by SQLite."""
    return ErrorsLeft(*store.expected_errors(scene, obj))
