#!/usr/bin/env bash
# Every figure in README.md comes from these commands (run from the repository root, with
# the shared data beside it). Training: about 74 min (diffusion) and 43 min (twin), one CPU
# thread each, run side by side. The evaluations ran as two single-thread processes side by
# side (A and B below) on the 2-core machine.
set -euo pipefail
DATA=${DATA:-../shared/data}
export OMP_NUM_THREADS=1
if [ "${TRAIN:-0}" = 1 ]; then
  snappose3d train --config cpu --data "$DATA/h36m" --out runs/cpu &
  snappose3d train --config cpu_twin --data "$DATA/h36m" --out runs/cpu_twin
  wait
  cp runs/cpu/best.safetensors snappose3d/weights/snappose3d_cpu.safetensors
  cp runs/cpu_twin/best.safetensors snappose3d/weights/snappose3d_cpu_twin.safetensors
fi
# A: Human3.6M S9/S11, all 4 cameras, every 100th frame, H = K = 20.
snappose3d evaluate --dataset h36m --data "$DATA/h36m" --out docs/results/h36m --stride 100 &
# B: H36MA, the sweeps over H and K (on 200 frames of an every-500th-frame pass), 3DHP's real frames, the demo.
{
  snappose3d evaluate --dataset h36ma --data "$DATA/h36m" --out docs/results/h36ma --stride 4
  snappose3d evaluate --dataset h36m --data "$DATA/h36m" --out docs/results/h36m_sweeps --stride 500 \
    --sweeps --sweep-frames 200
  python scripts/make_3dhp_sample.py "$DATA/3dhp/real_frames/test_3dhp_test.npz" runs/3dhp_real_frames_test.npz
  snappose3d evaluate --dataset 3dhp --data runs/3dhp_real_frames_test.npz --out docs/results/3dhp_real_frames
  snappose3d demo --out docs/demo
}
wait
