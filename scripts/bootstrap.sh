#!/usr/bin/env bash
# Set up vizlf on a fresh Debian 12 machine (Python 3.11, as root, no display)
# and run it.  Idempotent: a second run installs nothing and goes straight on.
#
#   bash scripts/bootstrap.sh run [ARGS...]   set up, then `vizlf ARGS`; no ARGS:
#                                             the main job (the viewer on the
#                                             default scene, or without a display
#                                             its snapshot in out/default-window.png)
#   bash scripts/bootstrap.sh test [ARGS...]  set up, then the whole test suite
#   bash scripts/bootstrap.sh setup           set up only
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
VENV="$ROOT/.venv"
STAMP="$VENV/.vizlf-install-stamp"

# Xvfb and the xcb/GL libraries Qt and VTK load at run time (the Qt tests
# start their own Xvfb); python3-venv for `python3 -m venv` on Debian.
APT_PACKAGES=(python3 python3-venv xvfb xauth libxcb-cursor0 libxkbcommon-x11-0
              libxcb-icccm4 libxcb-keysyms1 libxcb-shape0 libxcb-xinerama0 libxcb-randr0
              libxcb-image0 libxcb-render-util0 libegl1 libgl1 libglib2.0-0 libfontconfig1
              libdbus-1-3)

log() { printf 'bootstrap: %s\n' "$*" >&2; }

installed() {
    dpkg-query -W -f='${Status}' "$1" 2>/dev/null | grep -q "install ok installed"
}

setup_apt() {
    local missing=() p
    for p in "${APT_PACKAGES[@]}"; do
        installed "$p" || missing+=("$p")
    done
    [ ${#missing[@]} -eq 0 ] && return 0
    local sudo=()
    if [ "$(id -u)" -ne 0 ]; then
        command -v sudo >/dev/null || { log "need root (or sudo) to install: ${missing[*]}"; exit 1; }
        sudo=(sudo)
    fi
    log "installing system packages: ${missing[*]}"
    "${sudo[@]}" apt-get update -qq
    "${sudo[@]}" env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
        --no-install-recommends "${missing[@]}"
}

setup_venv() {
    if [ ! -x "$VENV/bin/python" ]; then
        python3 -c 'import sys; sys.exit(sys.version_info < (3, 11))' \
            || { log "Python >= 3.11 required, found $(python3 --version 2>&1)"; exit 1; }
        log "creating $VENV"
        python3 -m venv "$VENV"
    fi
    local want
    want="$(sha256sum pyproject.toml | cut -d' ' -f1)"
    if [ "$(cat "$STAMP" 2>/dev/null)" != "$want" ]; then
        log "installing vizlf and its dependencies into $VENV (a few minutes the first time)"
        # Build-backend chatter goes to a log; shown only if the install fails.
        "$VENV/bin/python" -m pip install --disable-pip-version-check -e '.[test]' \
            > "$VENV/pip-install.log" 2>&1 \
            || { tail -n 40 "$VENV/pip-install.log" >&2; log "pip install failed (log: $VENV/pip-install.log)"; exit 1; }
        printf '%s\n' "$want" > "$STAMP"
    fi
}

setup() {
    setup_apt
    setup_venv
    # Off-screen VTK renders through EGL: no X server needed, no X warning.
    export VTK_DEFAULT_OPENGL_WINDOW=vtkEGLRenderWindow
    [ -n "${DISPLAY:-}" ] || export MPLBACKEND=Agg
}

cmd="${1:-run}"
[ $# -gt 0 ] && shift
case "$cmd" in
    setup) setup ;;
    run)
        setup
        if [ $# -gt 0 ]; then exec "$VENV/bin/vizlf" "$@"; fi
        # The main job: the viewer on the default scene; without a display,
        # the whole window rendered off screen (vizlf starts its own Xvfb).
        if [ -n "${DISPLAY:-}" ]; then exec "$VENV/bin/vizlf" app default; fi
        "$VENV/bin/vizlf" info default
        exec "$VENV/bin/vizlf" snapshot default --out out/default-window.png ;;
    test)
        setup
        # The import rules (pyproject [tool.importlinter]) before the tests.
        "$VENV/bin/lint-imports" --no-cache
        exec "$VENV/bin/python" -m pytest -q "$@" ;;
    *) log "usage: bash scripts/bootstrap.sh {run|test|setup} [ARGS...]"; exit 2 ;;
esac
