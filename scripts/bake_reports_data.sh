#!/usr/bin/env bash
# Bakes the MakeHuman datasets behind the committed reports (Table 1, mocap hold-out, export,
# validation). Resumable: rerun to continue. About 20-30 min on an idle 2-core machine, plus
# ~40 min for the mocap set.
#   train: the default 4130-frame synthetic library (seed 0) at 128 spp (least squares averages
#          the noise; the fit sees 4130 frames, as in the paper)
#   test:  held-out sequences (a library synthesized with seed 1), every 14th frame, 4096 spp
#   mocap: the 15 real DeepMimic mocap clips at 15 fps (504 frames), 4096 spp
#   broad: the train set plus 826 frames of the range-of-motion class (`rom`, seed 0) at 128 spp,
#          for the models scored on the mocap. It starts as a copy of the train set (features
#          upgraded): the bake then traces only the new frames, and the result is the dataset a
#          fresh bake of both motions gives (AO samples are keyed by the dataset frame number).
set -euo pipefail
cd "$(dirname "$0")/.."
A=${AOMITSUBA:-.venv/bin/aomitsuba}
D=${DATA:-data}
$A assets fetch --mocap
for ds in "$D/mh_test4096.zarr" "$D/mh_train128.zarr" "$D/mh_mocap4096.zarr"; do
  if [ -e "$ds" ]; then $A dataset upgrade "$ds"; fi  # baked under an older feature version
done
$A bake --character makehuman --motion synth:4130:1 --frames 0:4130:14 --spp 4096 --out "$D/mh_test4096.zarr"
$A bake --character makehuman --motion synth:4130:0 --spp 128 --out "$D/mh_train128.zarr"
$A motion mocap --out "$D/mocap15.npz"
$A bake --character makehuman --motion "$D/mocap15.npz" --spp 4096 --out "$D/mh_mocap4096.zarr"
$A motion synth --classes rom --frames 826 --seed 0 --out "$D/rom826.npz"
if [ ! -e "$D/mh_broad128.zarr" ]; then
  cp -r "$D/mh_train128.zarr" "$D/.mh_broad128.copy" && $A dataset upgrade "$D/.mh_broad128.copy" \
    && mv "$D/.mh_broad128.copy" "$D/mh_broad128.zarr"
fi
$A bake --character makehuman --motion synth:4130:0 --motion "$D/rom826.npz" --spp 128 --out "$D/mh_broad128.zarr"
