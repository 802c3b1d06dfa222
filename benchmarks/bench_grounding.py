"""What grounding ("segment, then match", model.grounding) costs beside a detection: proposals per cloud, matching per prompt.

Run: ``python -m benchmarks.bench_grounding [--checkpoint CKPT] [--repeats N]``. On the real frames kept in
``data/real-frames/frames`` (their model clouds, 8192 points). The baseline, measured in the same run, is
the detection pipeline's further prompt on a cloud already encoded (shipped checkpoint, 64 grasps) - the
latency a viewer user waits for per prompt. Proposals depend only on the cloud and are cached with it, so
a further prompt pays the match alone; the first prompt on a new cloud pays both. Target (issue 32):
grounding adds at most 50 ms per prompt. The checkpoint's own matcher is timed; a checkpoint without one
gets an untrained matcher of the same size (the cost does not depend on the weights).
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np
import torch

from app.clouds.source_dataset import open_scenes
from model.grounding.ground import Grounder
from model.grounding.matcher import GroundingModel, Matcher
from model.sampling.default_checkpoint import DEFAULT_CHECKPOINT
from model.sampling.detector import Detector
from model.sampling.pipeline import Pipeline
from model.sampling.plan import DetectRequest

ROOT = Path(__file__).resolve().parents[1]
BUDGET_S = 0.05


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", default=str(DEFAULT_CHECKPOINT), help="default: the shipped checkpoint")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    torch.set_num_threads(1)
    ds = open_scenes(ROOT / "data" / "real-frames")
    detector = Detector.from_checkpoint(args.checkpoint)
    model = detector.grounding or GroundingModel(Matcher(detector.text_encoder.dim), {})
    detector.grounding = None  # the baseline is the detection alone
    pipeline = Pipeline(detector)
    detect, first, further = [], [], []
    for sid in ds.scene_ids():
        points, prompts = ds.load_points(sid), ds.load_prompts(sid)
        pipeline.run(points, DetectRequest(prompts[0], n=64))  # the scene's encoding is made: later prompts are "further"
        grounder = Grounder(model)
        for r in range(args.repeats):
            prompt = prompts[(r + 1) % len(prompts)]
            start = time.perf_counter()
            pipeline.run(points, DetectRequest(prompt, n=64, seed=r))
            detect.append(time.perf_counter() - start)
            text = detector.encode_text([prompt])[0].numpy()
            if r == 0:
                start = time.perf_counter()
                grounder.ground(points, prompt, text)
                first.append(time.perf_counter() - start)
            start = time.perf_counter()
            grounder.ground(points, prompt, text)
            further.append(time.perf_counter() - start)
    base = statistics.median(detect)
    print(f"{len(ds.scene_ids())} real frames (data/real-frames/frames), {args.repeats} prompts each, 1 torch thread")
    print(f"{'case':44}{'median s':>10}{'x detection':>13}")
    for name, times in (("detection, further prompt (baseline)", detect), ("grounding, first prompt on a cloud", first),
                        ("grounding, further prompt (proposals cached)", further)):
        print(f"{name:44}{statistics.median(times):>10.4f}{statistics.median(times) / base:>13.3f}")
    verdict = "within" if statistics.median(further) <= BUDGET_S else "over"
    print(f"grounding per further prompt: {statistics.median(further) * 1000:.1f} ms, {verdict} the {BUDGET_S * 1000:.0f} ms budget; "
          f"first prompt on a cloud {statistics.median(first) * 1000:.0f} ms ({np.percentile(first, 90) * 1000:.0f} ms p90)")


if __name__ == "__main__":
    main()
