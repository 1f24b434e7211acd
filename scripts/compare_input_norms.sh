#!/usr/bin/env bash
# The input-normalisation comparison of docs/generalization.md: the `general` config cut to
# 8 epochs of 32,000 samples (256k, lr x0.8 a epoch), once per model.input_norm, and once
# more with "person" and clean 2D (no detector noise: the model "without item 4"); then
# every one of them on the held-out sets. About 4 min of one CPU thread per run.
# Usage: scripts/compare_input_norms.sh [OUT=runs/compare] (after scripts/make_generalization_sets.py)
set -euo pipefail
OUT=${1:-runs/compare}
DATA=${DATA:-../shared/data}
mkdir -p "$OUT"
short() {  # name, input_norm, extra TOML lines
  sed -e "s/^input_norm = .*/input_norm = \"$2\"/" -e 's/^samples_per_epoch = .*/samples_per_epoch = 32000/' \
      -e 's/^epochs = .*/epochs = 8/' -e 's/^lr_decay = .*/lr_decay = 0.8/' -e 's/^val_every = .*/val_every = 8/' \
      -e "s/^name = .*/name = \"compare_$1\"/" snappose3d/configs/general.toml > "$OUT/$1.toml"
  printf '%b' "${3:-}" >> "$OUT/$1.toml"
}
for norm in screen person rays crop; do short "$norm" "$norm"; done
short person_clean2d person '\n[synthesis.noise]\nclean_fraction = 1.0\n'
for run in screen person rays crop person_clean2d; do
  [ -f "$OUT/$run/last.safetensors" ] || snappose3d train --config "$OUT/$run.toml" --data "$DATA/h36m" --out "$OUT/$run" \
    > "$OUT/$run.log" 2>&1
done
python scripts/generalization_table.py --out "$OUT/eval" --h36m-stride 400 --no-noise-sweep \
  $(for run in screen person rays crop person_clean2d; do echo --model "$run=$OUT/$run/last.safetensors"; done)
