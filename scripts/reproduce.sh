#!/usr/bin/env bash
# Every figure in README.md comes from these commands (run from the repository root, with
# the shared data beside it). Training (TRAIN=1): the `cpu` model and the twin, about 74 and
# 43 min on one CPU thread each, side by side; then the shipped `cpu_visibility` model,
# the `cpu` model fine-tuned with joint dropout, about 57 min. The evaluations run as two
# single-thread processes side by side (A and B below) on the 2-core machine; the
# benchmarks (C) run alone afterwards, on a quiet machine.
set -euo pipefail
DATA=${DATA:-../shared/data}
export OMP_NUM_THREADS=1
W=snappose3d/weights
# Sections A and B score the Human3.6M-only model `cpu_visibility` (the README's "Results of
# the Human3.6M models"); G scores the default, `general`.
OLD="--checkpoint $W/snappose3d_cpu_visibility.safetensors --twin $W/snappose3d_cpu_twin.safetensors"
if [ "${TRAIN:-0}" = 1 ]; then
  snappose3d train --config cpu --data "$DATA/h36m" --out runs/cpu &
  snappose3d train --config cpu_twin --data "$DATA/h36m" --out runs/cpu_twin
  wait
  cp runs/cpu/best.safetensors $W/snappose3d_cpu.safetensors
  cp runs/cpu_twin/best.safetensors $W/snappose3d_cpu_twin.safetensors
  snappose3d train --config cpu_visibility --init $W/snappose3d_cpu.safetensors --data "$DATA/h36m" \
    --out runs/cpu_visibility
  cp runs/cpu_visibility/best.safetensors $W/snappose3d_cpu_visibility.safetensors
  snappose3d export --onnx $W/snappose3d_cpu_visibility.onnx
fi
# G: generalization (GEN=1): MediaPipe's 2D error (the noise model's fit), the Pose2Sim
# reference, the held-out sets, the input-normalisation comparison (short runs), the shipped
# `general` model (config general_coverage_mpjpe), its twin and `large` (general_coverage_mpjpe_d32)
# side by side on one thread each (about 2 h, 1.5 h and 5 h beside each other), and the
# generalization tables (docs/generalization.md).
if [ "${GEN:-0}" = 1 ]; then
  P2S=${P2S:-../shared/samples/pose2sim_multiperson}
  python scripts/pose2sim_reference.py --videos "$P2S/videos" --calibration "$P2S/calibration/Calib.qca.txt" \
    --out runs/pose2sim/reference.npz
  python scripts/measure_detector_noise.py --out docs/results/detector_noise
  python scripts/make_generalization_sets.py --data "$DATA" --out runs/sets
  snappose3d train --config general_coverage_mpjpe --data "$DATA/h36m" --out runs/general_coverage_mpjpe \
    > runs/general_coverage_mpjpe.log 2>&1 &
  snappose3d train --config general_coverage_mpjpe_d32 --data "$DATA/h36m" --out runs/general_coverage_mpjpe_d32 \
    > runs/general_coverage_mpjpe_d32.log 2>&1 &
  snappose3d train --config general_coverage_twin --data "$DATA/h36m" --out runs/general_coverage_twin \
    > runs/general_coverage_twin.log 2>&1
  scripts/compare_input_norms.sh runs/compare2
  wait
  cp runs/general_coverage_mpjpe/last.safetensors $W/snappose3d_general.safetensors
  cp runs/general_coverage_twin/last.safetensors $W/snappose3d_general_twin.safetensors
  cp runs/general_coverage_mpjpe_d32/last.safetensors $W/snappose3d_large.safetensors
  snappose3d export --onnx $W/snappose3d_general.onnx --checkpoint $W/snappose3d_general.safetensors
  snappose3d export --onnx $W/snappose3d_large.onnx --checkpoint $W/snappose3d_large.safetensors
  python scripts/generalization_table.py --out docs/results/generalization \
    --model general=$W/snappose3d_general.safetensors,$W/snappose3d_general_twin.safetensors \
    --model cpu_visibility=$W/snappose3d_cpu_visibility.safetensors,$W/snappose3d_cpu_twin.safetensors \
    --noise-model person_noisy=runs/compare2/person/last.safetensors \
    --noise-model person_clean2d=runs/compare2/person_clean2d/last.safetensors
  python scripts/generalization_table.py --out docs/results/generalization_test_flip \
    --model general=$W/snappose3d_general.safetensors,$W/snappose3d_general_twin.safetensors --no-noise-sweep --test-flip
  # (c) on the limb joints alone (the reference's hips are MediaPipe's), with and without the flip
  python scripts/generalization_table.py --out docs/results/generalization_limbs --sets cl --no-noise-sweep \
    --model general=$W/snappose3d_general.safetensors,$W/snappose3d_general_twin.safetensors \
    --model cpu_visibility=$W/snappose3d_cpu_visibility.safetensors,$W/snappose3d_cpu_twin.safetensors
  python scripts/generalization_table.py --out docs/results/generalization_limbs_test_flip --sets cl --no-noise-sweep \
    --test-flip --model general=$W/snappose3d_general.safetensors,$W/snappose3d_general_twin.safetensors
  # the large model at the defaults (the test flip), and predict end to end with it
  python scripts/generalization_table.py --out docs/results/generalization_large_test_flip --test-flip --no-noise-sweep \
    --model large=$W/snappose3d_large.safetensors
  python scripts/measure_predict_world.py --videos "$P2S/videos" \
    --reference runs/pose2sim/reference.npz --out docs/results/floor/predict_pose2sim_large_test_flip --test-flip \
    --model large
  snappose3d evaluate --dataset npz --data runs/sets/bandai_heldout.npz --out docs/results/generalization/bandai_sweeps \
    -K 2 --sweeps --sweep-frames 200
fi
# A: Human3.6M S9/S11, all 4 cameras, every 100th frame, H = K = 20 (the paper's protocol); H36MA.
{
  snappose3d evaluate $OLD --dataset h36m --data "$DATA/h36m" --out docs/results/h36m --stride 100
  snappose3d evaluate $OLD --dataset h36ma --data "$DATA/h36m" --out docs/results/h36ma --stride 4
} &
# B: hidden joints (K = 2, the inference default), the sweeps over H and K, 3DHP's real frames,
# the demo, the predict picture and the viewer's (Playwright and Debian's chromium).
{
  snappose3d evaluate $OLD --dataset h36m --data "$DATA/h36m" --out docs/results/h36m_hidden --stride 100 -K 2 \
    --hidden-joints 1,2,3,6 --hidden-baseline $W/snappose3d_cpu.safetensors
  snappose3d evaluate $OLD --dataset h36m --data "$DATA/h36m" --out docs/results/h36m_sweeps --stride 500 \
    --sweeps --sweep-frames 200
  python scripts/make_3dhp_sample.py "$DATA/3dhp/real_frames/test_3dhp_test.npz" runs/3dhp_real_frames_test.npz
  snappose3d evaluate $OLD --dataset 3dhp --data runs/3dhp_real_frames_test.npz --out docs/results/3dhp_real_frames
  snappose3d demo --out docs/demo
  snappose3d predict snappose3d/assets/pose2sim_cam03_frame0.jpg --out docs/predict --no-viewer
  snappose3d predict snappose3d/assets/pose2sim_cam03_frame0.jpg --out runs/viewer_page
  python scripts/viewer_screenshot.py runs/viewer_page/pose2sim_cam03_frame0.html docs/viewer/pose2sim_cam03_frame0.png
}
wait
# C: benchmarks (their output is copied into the README).
if [ "${BENCH:-0}" = 1 ]; then
  unset OMP_NUM_THREADS
  python benchmarks/bench_lift.py | tee docs/results/bench_lift.txt
  python benchmarks/bench_accuracy.py --data "$DATA/h36m" | tee docs/results/bench_accuracy.txt
  python benchmarks/bench_predict.py --parts runtime | tee docs/results/bench_predict.txt
  python benchmarks/bench_predict.py --parts defaults --old-rev c11e87f --frames 60 \
    | tee docs/results/bench_predict_defaults.txt
  python benchmarks/bench_test_flip.py --models general,large | tee docs/results/bench_models.txt
fi
# D: the image-branch ablation on synthetic renders (ABLATION=1): render (about 4 min), train
# pose only, context only and both side by side on one thread each (the image models about
# 40 min on 2 cores), score each on the rendered S9/S11 test split, H = K = 20.
if [ "${ABLATION:-0}" = 1 ]; then
  SYN=${SYN:-runs/synthetic_data}
  snappose3d render-synthetic --data "$DATA/h36m" --out "$SYN" --split train --subjects S1,S5,S6,S7 --stride 64
  snappose3d render-synthetic --data "$DATA/h36m" --out "$SYN" --split validation --subjects S8 --stride 400
  snappose3d render-synthetic --data "$DATA/h36m" --out "$SYN" --split test --subjects S9,S11 --stride 200
  python scripts/synthetic_samples.py "$SYN" test docs/results/synthetic_samples.jpg
  for v in pose image both; do
    snappose3d train --config synthetic_$v --data "$SYN" --out runs/synthetic_$v &
  done
  wait
  for v in pose image both; do
    snappose3d evaluate --checkpoint runs/synthetic_$v/best.safetensors --dataset images --data "$SYN" \
      --split test --stride 2 --out docs/results/synthetic_$v
    cp runs/synthetic_$v/log.csv docs/results/synthetic_$v/train_log.csv
  done
fi
# E: the paper's protocol from VideoPose3D's files (VP3D=1): write them from the mocap (gt 2D,
# and detector-like 2D with scores), train the `cpu` config on S1, S5, S6, S7, S8 from the
# noisy 2D (about 50 min on one thread), score it on S9 and S11 (every 100th frame, H = 20,
# K = 2) with the noisy and with the ground-truth 2D. A researcher with the real files gives
# --data data_3d_h36m.npz --keypoints data_2d_h36m_cpn_ft_h36m_dbb.npz instead.
if [ "${VP3D:-0}" = 1 ]; then
  python scripts/videopose3d_from_mocap.py --data "$DATA/h36m" --out runs/vp3d --detector-noise
  snappose3d train --config cpu --data-format videopose3d --data runs/vp3d/data_3d_h36m.npz \
    --keypoints runs/vp3d/data_2d_h36m_noisy.npz --cameras "$DATA/h36m/cameras.pkl" --out runs/vp3d_cpu
  for kp in noisy gt; do
    snappose3d evaluate --checkpoint runs/vp3d_cpu/best.safetensors --dataset h36m --data-format videopose3d \
      --data runs/vp3d/data_3d_h36m.npz --keypoints runs/vp3d/data_2d_h36m_$kp.npz --cameras "$DATA/h36m/cameras.pkl" \
      --stride 100 -K 2 --out docs/results/videopose3d_$kp
  done
  cp runs/vp3d_cpu/log.csv docs/results/videopose3d_noisy/train_log.csv
fi
# F: the front end (FRONT=1): the labelled person set (needs the Pose2Sim reference of G),
# people found and joints hidden by the detector (about 7 min on one thread), and tracks per
# person (docs/results/tracking; its "old" row ran the previous revision from a worktree).
if [ "${FRONT:-0}" = 1 ]; then
  P2S=${P2S:-../shared/samples/pose2sim_multiperson}
  python scripts/make_person_set.py --data "$DATA" --samples "$(dirname "$P2S")" \
    --reference runs/pose2sim/reference.npz --out runs/personset
  python scripts/measure_detection.py --set runs/personset --out docs/results/detection --label default \
    --thresholds 0.2,0.3,0.4,0.6,0.7,0.8
  python scripts/measure_detection.py --set runs/personset --out docs/results/detection --label proposals --proposals
  # the second set of the same kinds (docs/results/detection_heldout; its "previous" row ran revision 8d0e2d6)
  python scripts/make_person_set.py --data "$DATA" --samples "$(dirname "$P2S")" \
    --reference runs/pose2sim/reference.npz --seed 20261217 --pose2sim-offset 2 --out runs/personset_b
  python scripts/measure_detection.py --set runs/personset_b --out docs/results/detection_heldout --label default
  python scripts/measure_tracking.py --videos "$P2S/videos" --reference runs/pose2sim/reference.npz \
    --frames "$DATA/h36m/real_frames" --out docs/results/tracking --label new
fi
