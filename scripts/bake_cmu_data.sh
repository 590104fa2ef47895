#!/usr/bin/env bash
# Bakes the MakeHuman datasets of the real-motion reports (reports/table1_cmu*, the CMU rows of
# the README). Resumable: rerun to continue. The protocol (fixed before any score was seen):
#   library: the shipped CMU clips at 30 fps (`aomitsuba motion cmu`, 9,815 frames, 50 clips,
#            subjects 1, 3, 5, 6, 7), one motion file for both sets below.
#   train:   every 4th frame (7.5 fps, 2,454 frames) at 128 spp: least squares averages the noise.
#   test:    every 30th frame, offset 1 (1 fps, 328 frames, never a training frame) at 4096 spp
#            (GT noise ~0.0010 mean abs).
#   mocap:   the 15 DeepMimic clips at 5 fps (a second source, never trained on), 4096 spp.
#   cleared: train and test again, the same frames and spp, after `aomitsuba motion clear-arms`
#            (arms kept out of MakeHuman's torso and thighs; scripts/clearance_cmu.py).
# Models are scored held out by subject (leave one subject out): see scripts/table1_cmu.py.
set -euo pipefail
cd "$(dirname "$0")/.."
A=${AOMITSUBA:-.venv/bin/aomitsuba}
D=${DATA:-data}
mkdir -p "$D"
$A assets fetch --mocap
$A motion cmu --fps 30 --out "$D/cmu30.npz"
$A bake --character makehuman --motion "$D/cmu30.npz" --frames 0::4 --spp 128 --out "$D/cmu_train128.zarr"
$A bake --character makehuman --motion "$D/cmu30.npz" --frames 1::30 --spp 4096 --out "$D/cmu_test4096.zarr"
$A motion mocap --fps 5 --out "$D/mocap5.npz"
$A bake --character makehuman --motion "$D/mocap5.npz" --spp 4096 --out "$D/mh_mocap5_4096.zarr"
$A motion clear-arms "$D/cmu30.npz" --character makehuman --out "$D/cmu30_clear.npz"
$A bake --character makehuman --motion "$D/cmu30_clear.npz" --frames 0::4 --spp 128 --out "$D/cmu_clear_train128.zarr"
$A bake --character makehuman --motion "$D/cmu30_clear.npz" --frames 1::30 --spp 4096 --out "$D/cmu_clear_test4096.zarr"
