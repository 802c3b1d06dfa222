#!/usr/bin/env bash
# The shipped checkpoint's training folder: all 441 scenes of seed 1 and scenes 0-620 of seed 3
# (1,062 scenes), hard-linked into one Grasp-Anything-6D folder (the dataset reader refuses
# symbolic links that leave the folder). Scenes 700-739 of seed 3 are the validation folder.
# Run from the repository root after:
#   lgrasp6d synth --out data/train-seed1 --scenes 441 --seed 1 --workers 2
#   lgrasp6d synth --out data/train-seed3 --scenes 1200 --seed 3 --workers 2
set -euo pipefail
link() {  # link SRC DST ID...
  local src=$1 dst=$2; shift 2
  mkdir -p "$dst"/{pc,pc_mask,grasp,grasp_prompt}
  for id in "$@"; do
    ln -f "$src/pc/$id.npy" "$dst/pc/"
    ln -f "$src/grasp_prompt/$id.pkl" "$dst/grasp_prompt/"
    for f in "$src"/pc_mask/"${id}"_* "$src"/grasp/"${id}"_*; do
      [ -e "$f" ] && ln -f "$f" "$dst/$(basename "$(dirname "$f")")/"
    done
  done
}
ids() { local prefix=$1 from=$2 to=$3; for i in $(seq "$from" "$to"); do printf "%s-%06d\n" "$prefix" "$i"; done; }
link data/train-seed1 data/train-mix $(ids synth-1 0 440)
link data/train-seed3 data/train-mix $(ids synth-3 0 620)
link data/train-seed3 data/val-seed3 $(ids synth-3 700 739)
echo "data/train-mix: $(ls data/train-mix/pc | wc -l) scenes, data/val-seed3: $(ls data/val-seed3/pc | wc -l) scenes"
