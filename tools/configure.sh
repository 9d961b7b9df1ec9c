#!/usr/bin/env bash
# configure.sh OUT PKG... - what pkg-config says about each PKG, as make
# variables in OUT (build/config.mk, which the Makefile includes):
#   PKG_FOUND.PKG := 1 (or empty)   PKG_CFLAGS.PKG := ...   PKG_LIBS.PKG := ...
# A PKG written as PKG? is optional (the build does without it); any other
# package that pkg-config does not know is an error naming it. Run by make
# after tools/install-deps.sh, so that nothing is decided before the
# packages are in. OUT is rewritten only when its text changes: make then
# reads the makefiles again, and only then.
set -euo pipefail
out=$1
shift
mkvalue() { sed -e 's/ *$//' -e 's/\$/$$/g' -e 's/#/\\#/g'; }  # as make reads it back
text="# written by tools/configure.sh (make): what pkg-config finds"$'\n'
for arg in "$@"; do
    pkg=${arg%\?}
    if pkg-config --exists "$pkg" 2>/dev/null; then
        text+="PKG_FOUND.$pkg := 1"$'\n'
        text+="PKG_CFLAGS.$pkg := $(pkg-config --cflags "$pkg" | mkvalue)"$'\n'
        text+="PKG_LIBS.$pkg := $(pkg-config --libs "$pkg" | mkvalue)"$'\n'
    elif [ "$arg" != "$pkg" ]; then
        text+="PKG_FOUND.$pkg :="$'\n'
    else
        echo "configure: pkg-config finds no package '$pkg' (not installed, or outside PKG_CONFIG_PATH)" >&2
        exit 1
    fi
done
mkdir -p "$(dirname "$out")"
if [ "$(cat "$out" 2>/dev/null)"$'\n' != "$text" ]; then
    printf '%s' "$text" > "$out.tmp"
    mv -f "$out.tmp" "$out"
fi
