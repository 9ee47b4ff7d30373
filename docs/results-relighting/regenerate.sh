#!/bin/sh
# Every benchmark, figure and table of docs/results-relighting.md, with the
# current code (run from the repository root; about 30 min on 2 busy cores).
#   sh docs/results-relighting/regenerate.sh [python]
# Each bench writes its JSON and its printed table (.txt) beside this
# script; make_figures.py then renders the figures and rewrites the page's
# generated tables (and the setup table's field sizes).
set -e
PY=${1:-.venv/bin/python}
D=docs/results-relighting
bench() {
    name=$1; shift
    "$PY" -m vizlf -q bench relight "$@" --json "$D/$name.json" > "$D/$name.txt"
    echo "$name done"
}
bench knot-methods knot --methods A0,A1.1,A1.2,A1.3,A2.1,A2.2,A2.3 --filters none,uvst --frames 6 --threads 1
bench sphere-methods sphere --methods A0,A1.1,A1.2,A2.1,A2.2 --filters none,uvst --frames 6 --threads 1
bench knot-options knot --methods A1.1,A1.2,A2.2 --filters uvst --options none,thr=0.02,after,highlights,plane,after+plane,thr=0.02+after --frames 4 --threads 1
bench knot-lights knot --methods A1.2,A2.2 --filters none,uvst --lights 1,2,4,8 --frames 6 --repeats 5 --threads 1
bench knot-aims-1thread knot --methods A0,A2.2 --filters uvst --lights 4 --frames 6 --threads 1
bench knot-aims knot --methods A0,A2.2 --filters uvst --lights 4 --frames 6
bench knot-reconstructions knot --methods A0,A1.2,A2.2 --filters uvst --lights 1,4 --size 512x512 --frames 4 --reconstructions thesis,focal,depth
bench knot-plane-normals knot --methods A2.2 --filters uvst --lights 4 --size 512x512 --frames 4 --reconstructions thesis,depth --options none,plane,quadratic
"$PY" $D/clipped_highlights.py $D/sphere-a13-clipped.json
"$PY" $D/make_figures.py sphere knot options timing page sizes
