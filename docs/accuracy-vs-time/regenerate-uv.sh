#!/bin/sh
# The uv sweep of README.md ("knot: uv resolution against the
# plenoptic-sampling prediction"): measured again from scratch (--restart),
# then its table and reading rewritten from the sweep's results.json beside
# `vizlf plan knot --json` and the load average (run from the repository
# root; a few minutes):
#   sh docs/accuracy-vs-time/regenerate-uv.sh [python]
set -e
PY=${1:-.venv/bin/python}
D=docs/accuracy-vs-time
OUT=$D/knot/relight-uv-prediction
mkdir -p $OUT
"$PY" -m vizlf -q plan knot --size 128x128 --json $OUT/plan.json > /dev/null
before=$(cut -d' ' -f1 /proc/loadavg)
"$PY" -m vizlf -q sweep knot --technique relight --param uv=6,12,24,32,48 \
    --param reconstruction=thesis,depth --param method=A2.2 --param filter=uvst \
    --frames 2 --size 128x128 --restart --out $OUT
echo "{\"before\": $before, \"after\": $(cut -d' ' -f1 /proc/loadavg)}" > $OUT/load.json
"$PY" $D/uv_prediction.py $OUT $D/README.md
