#!/usr/bin/env bash
# size.sh DIR STRUCTS.o OBJ... - the core cross-compiled for Cortex-M7
# (-mcpu=cortex-m7 -mthumb -Os; make size compiles it into DIR, build/arm):
# flash (code + constants) of the core's objects OBJ without and with the
# default-tape table, static RAM, the caller-allocated structs
# (tools/size_structs.c, STRUCTS.o), the worst-case stack from the call
# graph in DIR, and a check that no soft-float helper is referenced.
set -euo pipefail
if [ $# -lt 3 ]; then
    echo "usage: size.sh DIR STRUCTS.o OBJ... (make size runs it)" >&2
    exit 2
fi
cd "$(dirname "$0")/.."
CC=${ARM_CC:-arm-none-eabi-gcc}
BIN=${CC%gcc}  # the binutils of the same toolchain: arm-none-eabi-size, -nm
OUT=$1 structs=$2
shift 2
objs=("$@")

table=0 flash=0 ram=0
while read -r text data bss _ _ file; do
    [ "$text" = text ] && continue
    if [[ "$file" == *plim_seq16_table.o ]]; then table=$((text + data)); continue; fi
    flash=$((flash + text + data)); ram=$((ram + data + bss))
done < <("${BIN}size" "${objs[@]}")
echo "core flash (code + constants, without table): $flash bytes ($(( (flash + 1023) / 1024 )) KiB)"
echo "default-tape lookup table (flash):            $table bytes"
echo "core static RAM (.data + .bss):               $ram bytes"
while read -r _ size _ name; do
    printf 'caller-allocated %-29s %d bytes\n' "${name#size_}:" "$((16#$size))"
done < <("${BIN}nm" -S "$structs")
# worst-case stack: the deepest path through the call graph (GCC's
# -fcallgraph-info), from the detector's two entry points
for entry in plim_det_run plim_det_markers; do
    python3 tools/stack_depth.py "$entry" "$OUT" | sed "s/^/stack, $entry: /"
done
soft=$("${BIN}nm" -u "${objs[@]}" | grep -E '__aeabi_(f|d|[ui]2[fd]|l2[fd])|__(add|sub|mul|div|neg|cmp|eq|ne|lt|le|gt|ge|unord)[sdt]f[23]|__(float|fix|extend|trunc)' || true)
if [ -n "$soft" ]; then
    echo "size: soft-float helpers referenced by the core:" >&2
    echo "$soft" >&2
    exit 1
fi
echo "soft-float helpers referenced: none"
