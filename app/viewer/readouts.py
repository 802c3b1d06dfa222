"""Markdown a viewer user reads about a result: the summary, the best-first table, one grasp.

Pure functions of a :class:`~app.viewer.result.Result`, so the text is tested without a GUI.
"""

from __future__ import annotations

import numpy as np

from app.viewer.result import Result
from model import defaults

TOP_LISTED = 10
METRIC_NAMES = {"success_rate": "success", "cr_twin": "CR (twin)", "cfr": "CFR", "target_rate": "target",
                "confusion_rate": "confusion"}
FINGER_CENTRE_M = 0.155  # from the grasp origin along the approach axis to between the fingertips


def summary(r: Result) -> str:
    """What was delivered, with which settings, how long each stage took, and the metrics raw beside delivered."""
    s, out = r.settings, r.delivery
    counts = {k: 0 for k in ("target", "other object", "elsewhere", "free", "empty", "collision")}
    for label in r.labels():
        counts[label] += 1
    guidance = f"NPG {out.form.describe()}" if out.form is not None else "no NPG"
    sampler = f"{s.sampler.upper()}-{out.steps}"
    t = out.timings
    repaired = sum(bool(x) for x in out.verdicts.repair)
    if s.raw:
        kind = f"**{len(out.widths)} raw samples** (no checks, repair or ranking)"
    else:
        kind = (f"**{len(out.widths)} grasps delivered** from {len(out.raw.widths)} samples · {out.passed} pass the checks"
                + (f" · {repaired} repaired" if repaired else "") + f" · ranked by {out.evaluator or 'support'}")
    lines = [] if out.grounding is None else [grounding_line(r)]
    lines += [
        kind,
        f"{sampler} · {guidance} · seed {s.seed}",
        f"encode {t['encode'] * 1000:.0f} ms · ground {t.get('ground', 0.0) * 1000:.0f} ms · sample {t['sample'] * 1000:.0f} ms · checks {t['check'] * 1000:.0f} ms"
        f" · repair {t['repair'] * 1000:.0f} ms · score {t['score'] * 1000:.0f} ms · total {t['total'] * 1000:.0f} ms"
        + (f" · {out.threads} torch thread{'s' if out.threads != 1 else ''}" if out.threads else ""),
        " · ".join(f"{k}: {v}" for k, v in counts.items() if v),
    ]
    if "first" in t:
        lines.append(f"final: all {len(out.raw.widths)} candidates (the first {len(out.widths)} were shown at {t['first'] * 1000:.0f} ms)")
    if r.target is not None:
        how = "" if r.target_similarity in (None, 1.0) else f" (prompt similarity {r.target_similarity:.2f})"
        lines.append(f"scored against object {r.target}{how}")
    for label, m in (("delivered", r.metrics), ("raw", r.raw_metrics)):
        if s.raw and label == "delivered":
            continue
        shown = " · ".join(f"{METRIC_NAMES[k]} {m[k]:.2f}" for k in METRIC_NAMES if k in m)
        if shown:
            lines.append(f"{label}: {shown}")
    if r.negative_nearest:
        prompt, sim = r.negative_nearest[0]
        lines.append(f"t̃ is nearest to “{prompt}” (cosine {sim:.2f})")
    if r.compare is not None:
        lines.append(f"purple: the same seed {'without' if out.npg else 'with'} NPG")
    return "  \n".join(lines)


def first_look(r: Result) -> str:
    """An early delivery's readout: which stage is shown and how long it took; the final one replaces it."""
    out = r.delivery
    lines = [] if out.grounding is None else [grounding_line(r)]
    lines += [f"**first look:** {out.stage}, {out.passed} pass the checks · refining with the rest…",
              f"shown after {out.timings['total'] * 1000:.0f} ms (encode {out.timings['encode'] * 1000:.0f} ms · "
              f"sample {out.timings['sample'] * 1000:.0f} ms)"]
    return "  \n".join(lines)


def grounding_line(r: Result) -> str:
    """Which object the grasps are for, or that nothing here matches the prompt (then the grippers are greyed)."""
    g = r.delivery.grounding
    line = g.readout(r.settings.prompt)
    if not g.found:
        on = ("the closest match" if defaults.SAMPLE_ON_BEST_GUESS and g.mask is not None
              else "the model's own guesses")
        return f"**{line}**: the grey grasps are on {on}; point at the object to grasp it"
    return f"**{line}**"


def best_first_table(r: Result) -> str:
    """The first :data:`TOP_LISTED` grasps: check (and repair), score, width, held points, centre."""
    out = r.delivery
    v = out.verdicts
    rows = ["| # | check | score | width mm | held | centre (m) |", "|---|---|---|---|---|---|"]
    for i in range(min(TOP_LISTED, len(out.widths))):
        centre = out.poses[i, :3, 3] + out.poses[i, :3, 2] * FINGER_CENTRE_M
        note = f" ({v.repair[i]})" if v.repair[i] else ""
        rows.append(
            f"| {i + 1} | {r.checks.label(i)}{note} | {v.score[i]:.2f} | {out.widths[i] * 1000:.0f} | {v.held[i]} | "
            f"{centre[0]:+.3f} {centre[1]:+.3f} {centre[2]:+.3f} |"
        )
    return "**Best first**\n\n" + "\n".join(rows)


def grasp_details(r: Result, index: int) -> str:
    """One delivered grasp: rank, check, the reason for its verdict, width, score, support and its 4x4 pose."""
    det = r.detection
    rank = int(np.nonzero(r.order == index)[0][0]) + 1
    rows = "  \n".join("`" + "  ".join(f"{v:+.3f}" for v in row) + "`" for row in det.poses[index])
    v = r.delivery.verdicts
    return (
        f"**Grasp {index}** (rank {rank}) · {r.checks.label(index)} · {v.reason(index)} · width {det.widths[index] * 1000:.1f} mm · "
        f"score {v.score[index]:.2f} · support {v.support[index]}  \n{rows}"
    )
