"""Review speed in a real browser: keys against clicking the panel's buttons, on the same queue.

Run: ``python -m benchmarks.bench_review_keys [--decisions 40]``. Drives headless Debian chromium
through ``tests/app/viewer/test_browser_review.py`` (one scripted session: a noisy synthetic set,
lifted, its doubt queue in the Annotate panel) and prints, per way of deciding, decisions a
minute and the time from the key press (or click) to the next grasp shown by the panel. The
buttons are the baseline, measured in the same session. The scripted reviewer decides as soon as
the next grasp is shown: the figures are the tool's ceiling, a person's thinking time comes on top.
Target (issue 21): key to next grasp <= 100 ms, >= 20 decisions a minute.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TEST = "tests/app/viewer/test_browser_review.py"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--decisions", type=int, default=40, help="decisions per way of deciding (default 40)")
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "timings.json"
        env = dict(os.environ, LGRASP6D_REVIEW_TIMINGS=str(out), LGRASP6D_REVIEW_DECISIONS=str(args.decisions))
        rc = subprocess.call([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", TEST], cwd=ROOT, env=env)
        if rc != 0 or not out.is_file():
            print(f"the scripted browser session failed (pytest exit {rc})", file=sys.stderr)
            return 1
        t = json.loads(out.read_text())
    base = t["buttons"]
    print("| way | decisions | decisions / min | key or click -> next grasp, median ms | p90 ms | max ms | speed vs buttons |")
    print("|---|---|---|---|---|---|---|")
    for way in ("keys", "buttons"):
        r = t[way]
        print(f"| {way} | {r['decisions']} | {r['per_minute']:.0f} | {r['median_ms']:.0f} | {r['p90_ms']:.0f} | {r['max_ms']:.0f} | "
              f"{r['per_minute'] / base['per_minute']:.2f}x |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
