#!/bin/sh
# Reproduces docs/results-visibility.md (run from the repository root).
set -e
out=docs/results-visibility
common="--frames 10 --size 512x512 --ratio 2 --nmax 1,5 --filters none,uv,st,uvst --trace-ratios 1,2,3,5,10"
for scene in turtles cows city; do
  vizlf bench visibility $scene $common --repeats 3 --json $out/$scene.json --plot $out/$scene-frames.png | tee $out/$scene.txt
done
vizlf bench visibility bunny-hd --frames 5 --size 512x512 --ratio 2 --nmax 1,5 --filters none,uv,st,uvst \
  --trace-ratios 1,2,3,5,10 --json $out/bunny-hd.json --plot $out/bunny-hd-frames.png | tee $out/bunny-hd.txt
# A finer field for the turtles (st 64x64 instead of 16x16), in its own file.
vizlf bench visibility turtles $common --repeats 3 --set 'parameterizations[0].st.resolution=[64, 64]' \
  --field "${VIZLF_CACHE:-$HOME/.cache/vizlf}/fields/turtles-st64-visibility.zarr" \
  --json $out/turtles-st64.json --plot $out/turtles-st64-frames.png | tee $out/turtles-st64.txt
# Temporal coherence over the last 3 frames.
vizlf bench visibility turtles $common --temporal 3 --json $out/turtles-temporal3.json | tee $out/turtles-temporal3.txt
# Example images (thesis Figs. 3.5-3.9 and 3.11): renders, side views, hole maps.
img="--frame 30 --size 384x384 --ratio 2"
vizlf render turtles --mode full $img --out $out/turtles-full.png
for cfg in "none 1" "uvst 1" "none 5" "uvst 5"; do
  set -- $cfg
  vizlf render turtles --mode culled $img --filter $1 --nmax $2 --out $out/turtles-$1-n$2.png \
    --side-out $out/turtles-$1-n$2-side.png --holes-out $out/turtles-$1-n$2-holes.png \
    --json $out/turtles-$1-n$2.json
done
vizlf render turtles --mode trace --frame 30 --size 384x384 --ratio 10 --out $out/turtles-trace10.png \
  --holes-out $out/turtles-trace10-holes.png --json $out/turtles-trace10.json
vizlf render turtles --mode culled --frame 30 --size 384x384 --ratio 2 --filter uvst --nmax 5 \
  --set 'parameterizations[0].st.resolution=[64, 64]' \
  --field "${VIZLF_CACHE:-$HOME/.cache/vizlf}/fields/turtles-st64-visibility.zarr" \
  --out $out/turtles-st64-uvst-n5.png --holes-out $out/turtles-st64-uvst-n5-holes.png \
  --json $out/turtles-st64-uvst-n5.json
for scene in cows city bunny-hd; do
  vizlf render $scene --mode full $img --out $out/$scene-full.png
  vizlf render $scene --mode culled $img --filter uvst --nmax 5 --out $out/$scene-uvst-n5.png \
    --side-out $out/$scene-uvst-n5-side.png --holes-out $out/$scene-uvst-n5-holes.png \
    --json $out/$scene-uvst-n5.json
done
# Build cost of each field as benchmarked (n_max 5), from scratch.
for scene in turtles cows city bunny-hd; do
  vizlf build $scene --set fields.visibility.nmax=5 --out /tmp/vizlf-build-$scene.zarr --rebuild
done | tee $out/build.txt
python docs/results-visibility/pareto.py
