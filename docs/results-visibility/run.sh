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
