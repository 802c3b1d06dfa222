"""Coverage-guided fuzzing (atheris) of the Grasp-Anything-6D file readers: ``.npy`` clouds and masks
(:func:`model.io.npy.loads_npy`), pickled grasps and prompts (:func:`model.io.safe_pickle.loads`), and
their validators in :mod:`model.io.ga6d_io`.

The first byte of an input picks the file kind (points, mask, grasps, prompts); the rest is the
file. It must validate or raise a one-line :class:`~model.errors.DatasetError` naming the file;
any other exception, or a numpy warning, is a crash. Run::

    python tests/fuzz/fuzz_dataset_files.py -runs=20000 [corpus_dir] [libFuzzer flags]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from model.io import ga6d_io, npy, safe_pickle  # noqa: E402
from model.errors import DatasetError  # noqa: E402

KINDS = ("pc/x.npy", "pc_mask/x_0.npy", "grasp/x_0", "grasp_prompt/x.pkl")


def read(kind: int, body: bytes):
    """What ``Dataset`` does with a file of this kind (its typed loaders, without the folder)."""
    label = KINDS[kind]
    if kind == 0:
        return ga6d_io.validate_points(npy.loads_npy(body, label), label)
    if kind == 1:
        return ga6d_io.validate_mask(npy.loads_npy(body, label), label)
    if kind == 2:
        return ga6d_io.validate_grasps(safe_pickle.loads(body, label), label)
    return ga6d_io.validate_prompts(safe_pickle.loads(body, label), label)


def one_input(data: bytes) -> None:
    if not data:
        return
    kind = data[0] % len(KINDS)
    try:
        read(kind, data[1:])
    except DatasetError as exc:
        text = str(exc)
        if "\n" in text or KINDS[kind] not in text:
            raise AssertionError(f"not a one-line message naming {KINDS[kind]}: {text!r}") from None


def seeds() -> dict[str, bytes]:
    """One valid file of each kind, as the dataset writers make them."""
    rng = np.random.default_rng(0)
    points = np.concatenate([rng.uniform(-0.3, 0.3, (16, 3)), rng.uniform(0, 1, (16, 3))], 1)
    poses = np.repeat(np.eye(4)[None], 3, 0)
    poses[:, :3, 3] = rng.uniform(-0.2, 0.2, (3, 3))
    return {
        "points": bytes([0]) + npy.dumps_npy(points),
        "mask": bytes([1]) + npy.dumps_npy((rng.uniform(size=16) > 0.5).astype(np.uint8)),
        "grasps": bytes([2]) + safe_pickle.dumps((poses, np.full(3, 0.05))),
        "prompts": bytes([3]) + safe_pickle.dumps(["grasp the red mug", "the small bottle"]),
    }


if __name__ == "__main__":
    from harness import fuzz

    fuzz(one_input, seeds, (npy, safe_pickle, ga6d_io))
