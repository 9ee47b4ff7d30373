#!/bin/sh
# Reproduces the "complete field" section of docs/results-visibility.md
# (issue 16; run from the repository root).
set -e
out=docs/results-visibility
common="--frames 6 --size 512x512 --ratio 2 --nmax 1,5 --filters none,uvst --trace-ratios 1,3,5 --repeats 3"
for scene in turtles cows city; do
  vizlf bench visibility $scene $common --variants thesis,complete --explain \
    --json $out/complete-$scene.json | tee $out/complete-$scene.txt
done
vizlf bench visibility turtles-hd --frames 3 --size 512x512 --ratio 2 --nmax 5 --filters none,uvst \
  --trace-ratios 3 --repeats 2 --variants thesis,complete --explain \
  --json $out/complete-turtles-hd.json | tee $out/complete-turtles-hd.txt
# Where the build's time goes against bare embreex.
vizlf bench visibility turtles --frames 1 --size 64x64 --nmax 1 --filters none --trace-ratios 1 \
  --repeats 5 --profile-build 8192 --json $out/build-profile.json | tee $out/build-profile.txt
# Hole maps coloured by cause (turtles, path frame 50).
vizlf render turtles --mode culled --frame 50 --filter uvst --nmax 5 --ratio 2 \
  --out $out/causes-thesis.png --holes-out $out/causes-thesis-holes.png
vizlf render turtles --mode culled --frame 50 --filter uvst --ratio 2 --variant complete \
  --set parameterizations=auto --out $out/causes-complete.png \
  --holes-out $out/causes-complete-holes.png
python docs/results-visibility/complete_table.py > $out/complete-tables.md
