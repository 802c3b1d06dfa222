"""``lgrasp6d train --data DIR --out RUN_DIR [...]``: train LGrasp6D (CPU, one GPU, or ``torchrun`` for several)."""

from __future__ import annotations

import argparse
import sys

from model.network.network import ANCHOR_MODES
from model.training.train import TrainConfig, train


def add_arguments(parser: argparse.ArgumentParser) -> None:
    d = TrainConfig(data="", out="")
    parser.add_argument("--data", required=True, help="Grasp-Anything-6D folder (the first 80%% of scenes by name are trained on)")
    parser.add_argument("--out", required=True, help="run folder: last.pt, log.jsonl, loss.png")
    parser.add_argument("--text-encoder", default=d.text_encoder, choices=["minilm", "clip"], help="frozen text encoder (default minilm)")
    parser.add_argument("--max-steps", type=int, default=d.max_steps, help=f"optimiser steps (default {d.max_steps})")
    parser.add_argument("--batch-scenes", type=int, default=d.batch_scenes, help=f"scene-prompt pairs per step (default {d.batch_scenes})")
    parser.add_argument("--grasps-per-scene", type=int, default=d.grasps_per_scene, help=f"grasps per pair (default {d.grasps_per_scene})")
    parser.add_argument("--lr", type=float, default=d.lr, help="Adam learning rate (default 1e-3)")
    parser.add_argument("--weight-decay", type=float, default=d.weight_decay, help="Adam weight decay (default 1e-4)")
    parser.add_argument("--checkpoint-every", type=int, default=d.checkpoint_every, help=f"steps between checkpoints (default {d.checkpoint_every})")
    parser.add_argument("--log-every", type=int, default=d.log_every, help=f"steps between log lines (default {d.log_every})")
    parser.add_argument("--seed", type=int, default=d.seed)
    parser.add_argument("--split", default=d.split, choices=["train", "all"], help="train on the 80%% split (default) or on everything")
    parser.add_argument("--max-scenes", type=int, default=None, help="use only the first K scenes of the split")
    parser.add_argument("--device", default=d.device, choices=["cpu", "cuda"])
    parser.add_argument("--clip-grad", type=float, default=d.clip_grad,
                        help="clip the gradient norm to this (default 1.0; 0 turns it off)")
    parser.add_argument("--freeze-encoder", action="store_true",
                        help="freeze the scene encoder and encode each scene once (fast CPU training of the denoiser)")
    parser.add_argument("--token-views", type=int, default=d.token_views,
                        help="with --freeze-encoder: encodings per scene under random FPS starts (default 4)")
    parser.add_argument("--canonical-grasps", action="store_true",
                        help="train on one pose per symmetric grasp (closing axis towards camera +x)")
    parser.add_argument("--representation", choices=("se3", "centred"), default="se3",
                        help="diffusion space: se3 (the paper's log coordinates) or centred (rotation vector, grasp centre "
                             "relative to the scene, width)")
    parser.add_argument("--local-tokens", action="store_true",
                        help="add each scene token's local description (sa1/sa2 features, colour, position at its "
                             "centroid) to the token: our addition, see MODEL_CARD.md")
    parser.add_argument("--anchor", nargs="?", const="mean", choices=ANCHOR_MODES, default=None,
                        help="predict grasp centres around the attended tokens (needs --local-tokens, --representation "
                             "centred): 'mean' (the default of a bare --anchor) aims at their attention-weighted mean, "
                             "'mixture' commits each grasp to one token; our addition, see MODEL_CARD.md")
    parser.add_argument("--init", metavar="CKPT", default=None,
                        help="start a new run from CKPT's weights (tensors that fit; new modules start fresh)")
    parser.add_argument("--ground-weight", type=float, default=d.ground_weight,
                        help="weight of the grounding loss: attention on the prompted object's tokens (default 0, "
                             "off; needs --freeze-encoder and --local-tokens)")
    parser.add_argument("--negative-branch", type=float, default=d.negative_branch, metavar="WEIGHT",
                        help="train the branch that receives the learned negative t~ to grasp the scene's other "
                             "objects (its attention grounded on their tokens with --ground-weight); 0 (default) off")
    parser.add_argument("--segment", action="store_true",
                        help="a text-conditioned segmentation head on the 512 sa2 centroids, trained with the exact "
                             "masks, restricts where the anchor puts grasps: segment, then grasp (needs --anchor, "
                             "--freeze-encoder, --ground-weight); our addition, see MODEL_CARD.md")
    parser.add_argument("--segment-weight", type=float, default=d.segment_weight, metavar="WEIGHT",
                        help=f"weight of the segmentation loss (default {d.segment_weight:g})")
    parser.add_argument("--eps-clip", type=float, default=None,
                        help="clamp the guided noise to [-C, C] when sampling this checkpoint (default: no clamp; "
                             "the reference clamps at 1)")
    parser.add_argument("--token-cache", metavar="DIR", default=None,
                        help="with --freeze-encoder: keep the scenes' encodings in DIR for later runs with the same "
                             "encoder, views and seed")
    parser.add_argument("--resume", action="store_true", help="continue from RUN_DIR/last.pt")


def run(args: argparse.Namespace) -> int:
    cfg = TrainConfig(
        data=args.data, out=args.out, text_encoder=args.text_encoder, max_steps=args.max_steps,
        batch_scenes=args.batch_scenes, grasps_per_scene=args.grasps_per_scene, lr=args.lr,
        weight_decay=args.weight_decay, checkpoint_every=args.checkpoint_every, log_every=args.log_every,
        seed=args.seed, split=args.split, device=args.device, max_scenes=args.max_scenes,
        freeze_encoder=args.freeze_encoder, clip_grad=args.clip_grad,
        token_views=args.token_views, canonical_grasps=args.canonical_grasps,
        representation=args.representation, local_tokens=args.local_tokens, init=args.init,
        ground_weight=args.ground_weight, eps_clip=args.eps_clip, token_cache=args.token_cache, anchor=args.anchor,
        negative_branch=args.negative_branch, segment=args.segment, segment_weight=args.segment_weight,
    )
    path = train(cfg, resume=args.resume, progress=sys.stderr.isatty())
    print(f"checkpoint: {path}")
    return 0
