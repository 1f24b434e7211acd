#!/usr/bin/env bash
# Every figure in README.md comes from these commands (run from the repository root, with
# the shared data beside it). Training takes about 80 min (diffusion) and 45 min (twin) on
# one CPU thread each; the evaluations about 30 min on 2 cores.
set -euo pipefail
DATA=${DATA:-../shared/data}
if [ "${TRAIN:-0}" = 1 ]; then
  snappose3d train --config cpu --data "$DATA/h36m" --out runs/cpu
  snappose3d train --config cpu_twin --data "$DATA/h36m" --out runs/cpu_twin
fi
snappose3d evaluate --dataset h36m --data "$DATA/h36m" --out docs/results/h36m --stride 64 --sweeps --sweep-frames 200
snappose3d evaluate --dataset h36ma --data "$DATA/h36m" --out docs/results/h36ma --stride 4
python scripts/make_3dhp_sample.py "$DATA/3dhp/real_frames/test_3dhp_test.npz" runs/3dhp_real_frames_test.npz
snappose3d evaluate --dataset 3dhp --data runs/3dhp_real_frames_test.npz --out docs/results/3dhp_real_frames
snappose3d demo --out docs/demo
