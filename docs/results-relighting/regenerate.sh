#!/bin/sh
# Every benchmark, figure and table of docs/results-relighting.md and the uv
# sweep of docs/accuracy-vs-time (its README's uv table), with the current
# code.  Run from the repository root:
#   sh docs/results-relighting/regenerate.sh [python]
# About 15-20 min on a quiet 2-core machine.  Each bench writes its JSON
# (with the machine and its load average) and its printed table (.txt)
# beside this script; make_figures.py then renders the figures and writes
# the page from results-relighting.md.in: every table and every number of
# the prose comes from those JSON files.
set -e
PY=${1:-.venv/bin/python}
D=docs/results-relighting
START=$(date +%s)
step() {
    echo "[$(( $(date +%s) - START )) s] $*"
}
bench() {
    name=$1; shift
    step "bench $name"
    "$PY" -m vizlf -q bench relight "$@" --json "$D/$name.json" > "$D/$name.txt"
}
# The whole-image reconstructions at 512x512 (the issue-15 aims, and the
# all-threads performance aims: A0 frame rate, A2.2 against Embree).
bench knot-reconstructions knot --methods A0,A1.2,A2.2 --filters uvst --lights 1,4 --size 512x512 --frames 4 --reconstructions thesis,focal,depth
bench knot-plane-normals knot --methods A2.2 --filters uvst --lights 4 --size 512x512 --frames 4 --reconstructions thesis,depth --options plane,quadratic,cloud
# Every method, without and with interpolation (errors; all threads).
bench knot-methods knot --methods A0,A1.1,A1.2,A1.3,A2.1,A2.2,A2.3 --filters none,uvst --frames 4
bench sphere-methods sphere --methods A0,A1.1,A1.2,A2.1,A2.2 --filters none,uvst --frames 4
# The thesis's options: errors against 'none' of the same run, so 256x256
# and one timed render suffice (interpolating after lighting is 10-20x slower).
bench knot-options knot --methods A1.1,A1.2,A2.2 --filters uvst --options none,thr=0.02,after,highlights,plane,after+plane,thr=0.02+after --size 256x256 --frames 4 --repeats 1
# Time against the number of lights on one thread (Fig. 4.15; also the
# one-thread performance aims, A0 and A2.2 with 4 lights).
bench knot-lights knot --methods A0,A1.2,A2.2 --filters none,uvst --lights 1,2,4,8 --frames 4 --repeats 5 --threads 1
step "A1.3 clipped highlights"
"$PY" $D/clipped_highlights.py $D/sphere-a13-clipped.json > $D/sphere-a13-clipped.txt
step "figures and the page"
"$PY" $D/make_figures.py sphere knot options timing page sizes
step "uv sweep of docs/accuracy-vs-time"
sh docs/accuracy-vs-time/regenerate-uv.sh "$PY"
step "done: $(( ($(date +%s) - START) / 60 )) min $(( ($(date +%s) - START) % 60 )) s in all"
