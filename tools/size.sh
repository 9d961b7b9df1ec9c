#!/usr/bin/env bash
# size.sh [--image N=ELF]... [--image-fullprintf ELF] DIR STRUCTS.o OBJ...
#
# The firmware cross-compiled for Cortex-M7 (-mcpu=cortex-m7 -mthumb -Os;
# make size compiles it into DIR, build/arm, and runs this):
#
#  1. the per-object sum, as earlier reports gave it: text + data of every
#     object OBJ (the core, the device layer, the generated tables), the
#     default-tape table apart, whether a board reaches it or not;
#  2. each linked image ELF (tools/size_board.c with the objects, newlib,
#     --gc-sections; N the detector workspace's profile length): flash
#     (text + rodata + data, the table counted apart) and static RAM
#     (data + bss), by part and by object from the linker map (ELF with
#     .map for .elf), the board's own RAM by symbol;
#  3. the caller-allocated structs (tools/size_structs.c, STRUCTS.o);
#  4. the worst-case stack (tools/stack_depth.py on GCC's call graph in
#     DIR, libc's frames from the image's disassembly) from the
#     measurement entry points, the board's request handler and its loop;
#  5. the RAM a board needs: the image's static RAM plus its loop's stack,
#     and the same beyond the profile (the capture line, the camera's);
#  6. the budget, 32 KiB flash and 16 KiB RAM beyond the profile, for the
#     first image (N = 1024, the budget case; the flash of every image is
#     the same: N sizes only .bss; the RAM of the others is reported against
#     it, not budgeted): over it, a warning ("over budget") naming the
#     figure; with SIZE_ENFORCE=1 it fails (exit 1) instead;
#  7. a check that the objects reference no soft-float helper, and that
#     the images link none of newlib's printf, strerror, strtol or malloc
#     (the device layer has its own formatter, firmware/device/text.c;
#     exit 1).
set -euo pipefail
usage() {
    echo "usage: size.sh [--image N=ELF]... [--image-fullprintf ELF] DIR STRUCTS.o OBJ... (make size runs it)" >&2
    exit 2
}
images=() fullprintf=
while [ $# -gt 0 ]; do
    case $1 in
    --image) [ $# -ge 2 ] || usage; images+=("$2"); shift 2 ;;
    --image-fullprintf) [ $# -ge 2 ] || usage; fullprintf=$2; shift 2 ;;
    --*) usage ;;
    *) break ;;
    esac
done
[ $# -ge 3 ] || usage
cd "$(dirname "$0")/.."
CC=${ARM_CC:-arm-none-eabi-gcc}
BIN=${CC%gcc}  # the binutils of the same toolchain: arm-none-eabi-size, -nm
OUT=$1 structs=$2
shift 2
objs=("$@")
FLASH_BUDGET=32768 RAM_BUDGET=16384
over=0

kib() { awk -v b="$1" 'BEGIN { printf "%.1f KiB", b / 1024 }'; }
budget() {  # budget WHAT BYTES LIMIT
    if [ "$2" -gt "$3" ]; then
        echo "size: over budget: $1 $2 bytes > $3 ($(kib "$3")), by $(($2 - $3))" >&2
        over=1
    else
        echo "size: within budget: $1 $2 bytes <= $3 ($(kib "$3")), $(($3 - $2)) to spare"
    fi
}

# ---------------------------------------------------------------- 1. per object
table=0 flash=0 ram=0
while read -r text data bss _ _ file; do
    [ "$text" = text ] && continue
    if [[ "$file" == *plim_seq16_table.o ]]; then table=$((text + data)); continue; fi
    flash=$((flash + text + data)); ram=$((ram + data + bss))
done < <("${BIN}size" "${objs[@]}")
echo "per-object sum (every object's text + data, unlinked; the figure of earlier reports):"
echo "  core + device layer flash (without table): $flash bytes ($(( (flash + 1023) / 1024 )) KiB)"
echo "  default-tape lookup table (flash):         $table bytes"
echo "  core + device layer static RAM:            $ram bytes"

# ---------------------------------------------------------------- 2. images
# the functions a call through a pointer reaches: the board's port
indirect=()
for f in port_lock port_unlock port_now_ns st_handle st_dir st_name st_write st_read st_rename st_crc32; do
    indirect+=(--indirect "tools/size_board.c:$f")
done
map_of() { echo "${1%.elf}.map"; }
declare -A img_ram img_flash
for spec in "${images[@]}"; do
    n=${spec%%=*} elf=${spec#*=}
    report=$(python3 tools/size_map.py "$(map_of "$elf")" --table "$OUT/obj/gen/plim_seq16_table.o")
    f=$(awk '$1 == "flash" { print $2 }' <<<"$report")
    r=$(awk '$1 == "ram" { print $2 }' <<<"$report")
    t=$(awk '$1 == "table" { print $2 }' <<<"$report")
    if [ "${t:-0}" -eq 0 ]; then
        echo "size: no plim_seq16_table.o in $(map_of "$elf"): the table cannot be counted apart" >&2
        exit 1
    fi
    img_flash[$n]=$((f - t)) img_ram[$n]=$r
    echo "linked image, N = $n ($elf; newlib nosys, --gc-sections):"
    echo "  flash (text + rodata + data, without the $t-byte table): $((f - t)) bytes ($(kib $((f - t))))"
    if [ "$n" = "${images[0]%%=*}" ]; then
        echo "  by part (flash, static RAM):"
        awk '$1 == "part" { printf "    %-30s %6d %6d\n", $2, $3, $4 }' <<<"$report"
        echo "  top objects (flash, static RAM; the table left out):"
        awk '$1 == "obj" && ++k <= 15 { printf "    %-30s %6d %6d\n", $4, $2, $3 }' <<<"$report"
    fi
    echo "  static RAM (.data + .bss): $r bytes; the board's part (tools/size_board.c) by symbol:"
    "${BIN}nm" -S -t d --size-sort -r "$elf" |
        awk '$4 ~ /^board_/ && $3 ~ /^[bBdD]$/ { printf "    %-30s %6d\n", $4, $2 }'
done
if [ -n "$fullprintf" ]; then
    report=$(python3 tools/size_map.py "$(map_of "$fullprintf")" --table "$OUT/obj/gen/plim_seq16_table.o")
    f=$(awk '$1 == "flash" { print $2 - 0 }' <<<"$report")
    t=$(awk '$1 == "table" { print $2 }' <<<"$report")
    r=$(awk '$1 == "ram" { print $2 }' <<<"$report")
    first=${images[0]%%=*}
    echo "the same with newlib's default snprintf (floating point, malloc, stdio; $fullprintf):"
    echo "  flash $((f - t)) bytes (+$((f - t - ${img_flash[$first]:-0}))), static RAM $r bytes (+$((r - ${img_ram[$first]:-0})))"
fi

# ---------------------------------------------------------------- 3. structs
while read -r _ size _ name; do
    printf 'caller-allocated %-29s %d bytes\n' "${name#size_}:" "$((16#$size))"
done < <("${BIN}nm" -S "$structs")

# ---------------------------------------------------------------- 4. stack
# the deepest path through the call graph (GCC's -fcallgraph-info) from
# each entry point; libc's functions from the first image's disassembly
elf_args=()
[ ${#images[@]} -gt 0 ] && elf_args=(--elf "${images[0]#*=}" --objdump "${BIN}objdump")
for entry in plim_det_run plim_det_markers; do
    python3 tools/stack_depth.py "$entry" "$OUT" | sed "s/^/stack, $entry: /"
done
loop=0
if [ ${#images[@]} -gt 0 ]; then
    for entry in plim_measure_profile plim_measure_frame board_request main; do
        line=$(python3 tools/stack_depth.py "$entry" "$OUT" "${elf_args[@]}" "${indirect[@]}")
        echo "stack, $entry: $line"
        [ "$entry" = main ] && loop=${line%% *}
    done
    req=$(python3 tools/stack_depth.py board_request "$OUT" "${elf_args[@]}" "${indirect[@]}")
    req=${req%% *}
    echo "  (main is the board's loop: it calls both; a board serving the bus from an"
    echo "   interrupt adds board_request's $req bytes and the exception frame)"
fi

# ---------------------------------------------------------------- 5, 6. budget
# the capture buffer (board_line, the profile itself) is the camera's:
# the budget is the RAM beyond it, as the detector's own figure always was
declare -A beyond
for spec in "${images[@]}"; do
    n=${spec%%=*} elf=${spec#*=}
    total=$((img_ram[$n] + loop))
    line=$("${BIN}nm" -S -t d "$elf" | awk '$4 == "board_line" { print $2 + 0 }')
    beyond[$n]=$((total - ${line:-0}))
    echo "RAM a board needs, N = $n: static ${img_ram[$n]} + stack $loop (main) = $total bytes ($(kib $total));"
    echo "  beyond the ${line:-0}-byte profile (the capture line): ${beyond[$n]} bytes ($(kib ${beyond[$n]}))"
done
if [ ${#images[@]} -gt 0 ]; then
    first=${images[0]%%=*}
    budget "linked image flash (without the table)" "${img_flash[$first]}" $FLASH_BUDGET
    budget "RAM a board needs beyond the profile (static + stack), N = $first" "${beyond[$first]}" $RAM_BUDGET
    for spec in "${images[@]:1}"; do
        n=${spec%%=*}
        echo "size: not budgeted (the budget is N = $first's): RAM a board needs beyond the profile, N = $n: ${beyond[$n]} bytes ($(kib ${beyond[$n]}); $((${beyond[$n]} - RAM_BUDGET)) beyond $RAM_BUDGET)"
    done
fi

# ---------------------------------------------------------------- 7. soft float
soft=$("${BIN}nm" -u "${objs[@]}" | grep -E '__aeabi_(f|d|[ui]2[fd]|l2[fd])|__(add|sub|mul|div|neg|cmp|eq|ne|lt|le|gt|ge|unord)[sdt]f[23]|__(float|fix|extend|trunc)' || true)
if [ -n "$soft" ]; then
    echo "size: soft-float helpers referenced by the core:" >&2
    echo "$soft" >&2
    exit 1
fi
echo "soft-float helpers referenced: none"
for spec in "${images[@]}"; do
    libc=$("${BIN}nm" "${spec#*=}" | awk '$3 ~ /^(_?_?s?v?f?i?printf(_r)?|_s?v?f?i?printf_r|_?strerror(_r)?|_?strtol?l?(_l)?|_malloc_r|_free_r|_realloc_r|malloc|free)$/ { print $3 }' || true)
    if [ -n "$libc" ]; then
        echo "size: ${spec#*=} links newlib's formatting or heap:" $libc >&2
        exit 1
    fi
done
echo "newlib printf, strerror, strtol, malloc linked: none"
if [ "$over" = 1 ]; then
    if [ "${SIZE_ENFORCE:-0}" = 1 ]; then
        echo "size: over budget (SIZE_ENFORCE=1): failing" >&2
        exit 1
    fi
    echo "size: over budget (warnings above; SIZE_ENFORCE=1 makes it fail)"
fi
