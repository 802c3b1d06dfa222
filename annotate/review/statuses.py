"""What a grasp's status in a review store can be, and how a grasp without a doubt score counts.

The machine's verdict (``auto_ok`` / ``auto_rejected``) until a person decides (``accepted`` / ``rejected``).
A grasp lifted before doubt scores existed (or by a run without them) has no doubt: the queue shows it
after every scored grasp, and the estimate of the errors left counts it as an even chance of being wrong;
both rules are written here and used in the store's SQL (:mod:`annotate.review.review_store`,
:mod:`annotate.review.store_totals`), and it prints as ``"doubt": null``.
"""

AUTO_OK, AUTO_REJECTED, ACCEPTED, REJECTED = "auto_ok", "auto_rejected", "accepted", "rejected"
DECISIONS = (ACCEPTED, REJECTED)
UNSCORED_SORT = -1.0  # sort key: below every doubt in 0..1
UNSCORED_ERRORS = 0.5  # expected wrong labels per unscored grasp
DOUBT_BANDS = (0.9, 0.5, 0.2, 0.05)  # the scene-by-scene order's bands of doubt, from the top (lower edges)
# the two rules in the store's SQL (``q`` is the doubts table): a grasp's sort key and its expected errors
SORT_KEY = f"COALESCE(q.doubt, {UNSCORED_SORT})"
EXPECTED_WRONG = f"COALESCE(q.doubt, {UNSCORED_ERRORS})"
