#!/usr/bin/env bash
# size.sh - the core cross-compiled for Cortex-M7 (-mcpu=cortex-m7 -mthumb -Os):
# flash (code + constants) without and with the default-tape table, static
# RAM, the caller-allocated structs, and a check that no soft-float helper
# is referenced. Run by 'make size' after the tables are generated.
set -euo pipefail
cd "$(dirname "$0")/.."
CC=${ARM_CC:-arm-none-eabi-gcc}
FLAGS="-mcpu=cortex-m7 -mthumb -Os -ffunction-sections -fdata-sections -std=c11 -Wall -Wextra -Werror -fstack-usage -fcallgraph-info=su"
OUT=build/arm
rm -rf "$OUT" && mkdir -p "$OUT"
srcs=(firmware/src/*.c firmware/src/*/*.c build/gen/*.c)
objs=()
for s in "${srcs[@]}"; do
    o="$OUT/$(basename "${s%.c}").o"
    "$CC" $FLAGS -Ifirmware/include -Ifirmware/src -Ifirmware/src/seq -Ifirmware/src/det -c "$s" -o "$o"
    objs+=("$o")
done
# sizes of the structs a caller allocates, read back as .bss symbol sizes
cat > "$OUT/structs.c" <<'C'
#include "plim/detect.h"
#include "plim/seq.h"
char size_plim_seq_t[sizeof(plim_seq_t)];
char size_plim_det_config_t[sizeof(plim_det_config_t)];
char size_plim_det_result_t[sizeof(plim_det_result_t)];
char size_detector_workspace_N4096[PLIM_DET_WORK_BYTES(4096)];
char size_detector_workspace_N1024[PLIM_DET_WORK_BYTES(1024)];
C
"$CC" $FLAGS -Ifirmware/include -c "$OUT/structs.c" -o "$OUT/structs.o"

table=0 flash=0 ram=0
while read -r text data bss _ _ file; do
    [ "$text" = text ] && continue
    if [[ "$file" == *plim_seq16_table.o ]]; then table=$((text + data)); continue; fi
    flash=$((flash + text + data)); ram=$((ram + data + bss))
done < <(arm-none-eabi-size "${objs[@]}")
echo "core flash (code + constants, without table): $flash bytes ($(( (flash + 1023) / 1024 )) KiB)"
echo "default-tape lookup table (flash):            $table bytes"
echo "core static RAM (.data + .bss):               $ram bytes"
while read -r _ size _ name; do
    printf 'caller-allocated %-29s %d bytes\n' "${name#size_}:" "$((16#$size))"
done < <(arm-none-eabi-nm -S "$OUT/structs.o")
# worst-case stack: the deepest path through the call graph (GCC's
# -fcallgraph-info), from the detector's two entry points
for entry in plim_det_run plim_det_markers; do
    ( cd "$OUT" && python3 ../../tools/stack_depth.py "$entry" . ) | sed "s/^/stack, $entry: /"
done
soft=$(arm-none-eabi-nm -u "${objs[@]}" | grep -E '__aeabi_(f|d|[ui]2[fd]|l2[fd])|__(add|sub|mul|div|neg|cmp|eq|ne|lt|le|gt|ge|unord)[sdt]f[23]|__(float|fix|extend|trunc)' || true)
if [ -n "$soft" ]; then
    echo "size: soft-float helpers referenced by the core:" >&2
    echo "$soft" >&2
    exit 1
fi
echo "soft-float helpers referenced: none"
