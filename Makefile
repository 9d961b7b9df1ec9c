# PLIM absolute linear encoder - top-level build.
#
#   make         install what is missing, build firmware (host) and .venv
#   make test    every suite; ends with "N passed, N failed"
#   make demo    the main job (see README.md)
#   make bench   benchmarks (figures go into docs/)
#   make size    Cortex-M7: a board's linked image (core, device layer,
#                newlib): flash, RAM, stack, against 32 KiB / 16 KiB; the
#                instructions plim_det_run() executes per profile (qemu-arm)
#   make clean   remove build/ (keeps .venv)
#
#   PLIM_LIBCAMERA=0  plim-sensor without the libcamera source even when
#                     libcamera-dev is installed (1: fail without it;
#                     unset: with it when pkg-config finds libcamera)
#   CFLAGS=...        added to every host C compile (CXXFLAGS: the C++ one)
#
# In this order, so that nothing is decided before what it depends on:
#  1. build/config.mk: tools/install-deps.sh installs the missing Debian
#     packages, then tools/configure.sh writes down what pkg-config says
#     about them. The Makefile includes it, so make makes it before
#     anything else and reads the makefiles again when its text changed.
#  2. build/flags/FLAVOUR.flags (also in build/asan, build/fuzz, build/arm):
#     the command line of one kind of compile, replaced only when it
#     changes; whatever is compiled that way depends on it, so a changed
#     flag (PLIM_LIBCAMERA, CFLAGS...) rebuilds what it affects.
#  3. TARGET.d: the headers each compile read (gcc -MMD -MP), read back by
#     make; generated headers are order-only prerequisites of what
#     includes them, so they exist before the first compile.

SHELL := /bin/bash
.DEFAULT_GOAL := all
.DELETE_ON_ERROR:
MAKEFLAGS += --no-builtin-rules
# Parallel jobs, one per processor (JOBS), unless the command line says
# how many (make -j1: one at a time). Only the top make sets it: a sub-make
# shares the top one's jobs; and not with `clean` among the goals (make
# clean all: the removal must come first). What makes this safe:
# tools/install-deps.sh runs one install at a time, and generated headers
# and sources are prerequisites (order-only for headers) of whatever reads
# them.
JOBS ?= $(shell nproc 2>/dev/null || echo 2)
ifeq ($(MAKELEVEL)$(filter -j%,$(MAKEFLAGS))$(filter clean,$(MAKECMDGOALS)),0)
MAKEFLAGS += -j$(JOBS)
endif

BUILD := build
VENV := .venv
PY := $(VENV)/bin/python
PLIM := $(VENV)/bin/plim

CC := gcc
CXX := g++
CFLAGS ?=
CXXFLAGS ?=
WARN := -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Werror
CSTD := -std=c11
# the core (firmware/src) and the device layer (firmware/device, which
# includes the generated register map) make libplim
CORE_INC := -Ifirmware/include -Ifirmware/src -Ifirmware/src/seq -Ifirmware/src/det \
            -Ifirmware/device -I$(BUILD)/gen
CFLAGS_CORE := $(CSTD) $(WARN) -O2 -fPIC $(CORE_INC)
DEPFLAGS := -MMD -MP
ARM_CC := arm-none-eabi-gcc
ARM_FLAGS := -mcpu=cortex-m7 -mthumb -Os -ffunction-sections -fdata-sections

# Debian packages: what building and testing need (chromium and its
# driver: the browser tests of plim web, tests/integration/test_web_browser.py).
DEPS_BUILD := gcc g++ make pkg-config libcmocka-dev libcjson-dev poppler-utils \
              libmodbus-dev zlib1g-dev libcamera-dev socat mbpoll chromium chromium-driver
DEPS_SIZE := gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-user

.PHONY: all deps deps-size firmware venv test demo bench size clean install FORCE

# ---------------------------------------------------------------- stage 1
# The packages, then what pkg-config says about them (PKG_FOUND.pkg,
# PKG_CFLAGS.pkg, PKG_LIBS.pkg, from build/config.mk): nothing below asks
# the system anything before. `make clean` needs neither.
CONFIG := $(BUILD)/config.mk
ifneq ($(filter-out 0 1,$(PLIM_LIBCAMERA)),)
$(error PLIM_LIBCAMERA=$(PLIM_LIBCAMERA): 0 (without the libcamera source), 1 (with it) or unset (with it when libcamera-dev is installed))
endif
# PKG? is optional (configure.sh); PLIM_LIBCAMERA=1 makes libcamera required
CONFIG_PKGS := libmodbus zlib libcjson cmocka libcamera$(if $(filter 1,$(PLIM_LIBCAMERA)),,?)
ifneq ($(filter-out clean,$(or $(MAKECMDGOALS),all)),)
include $(CONFIG)
endif

$(CONFIG): FORCE
	@tools/install-deps.sh $(DEPS_BUILD)
	@tools/configure.sh $@ $(CONFIG_PKGS)

FORCE:

deps: $(CONFIG)
	@:

# the Cortex-M7 compiler, installed before the first ARM compile
deps-size:
	@tools/install-deps.sh $(DEPS_SIZE)

# ---------------------------------------------------------------- flags files
# Flavour F compiles with $(CMD.F) and links with $(LIBS.F); its flags
# file $(call flags,F[,DIR]) (DIR/flags/F.flags, DIR: build) holds that
# text. Make writes it on every run but replaces the file only when the
# text differs, so its date, and what depends on it, moves only then.
flags = $(or $(2),$(BUILD))/flags/$(1).flags
flags-text = $(CMD.$(1)) $(LIBS.$(1))

%.flags: FORCE
	$(shell mkdir -p $(@D))$(file >$@.new,$(call flags-text,$(notdir $*)))
	@if cmp -s $@.new $@; then rm -f $@.new; \
	else $(if $(wildcard $@),echo "$@: the flags changed";) mv -f $@.new $@; fi

# what is compiled with $(DEPFLAGS): their .d files are read at the end
DEP_TARGETS :=

# ---------------------------------------------------------------- sources
CORE_SRC := $(wildcard firmware/src/*.c firmware/src/*/*.c firmware/device/*.c)
GEN_SRC := $(BUILD)/gen/plim_seq_polys.c $(BUILD)/gen/plim_seq16_table.c \
           $(BUILD)/gen/plim_seq_default.c
CORE_SRC_OBJ := $(patsubst %.c,$(BUILD)/obj/%.o,$(CORE_SRC))
GEN_OBJ := $(patsubst $(BUILD)/gen/%.c,$(BUILD)/obj/gen/%.o,$(GEN_SRC))
CORE_OBJ := $(CORE_SRC_OBJ) $(GEN_OBJ)

TEST_SRC := $(wildcard tests/firmware/test_*.c)
TEST_BIN := $(patsubst tests/firmware/%.c,$(BUILD)/tests/%,$(TEST_SRC))

all: venv firmware

firmware: $(BUILD)/lib/libplim.a $(BUILD)/lib/libplim.so $(BUILD)/bin/plim-bench \
          $(BUILD)/bin/plim-detect $(BUILD)/bin/plim-sensor

# ---------------------------------------------------------------- python
# In two steps, so that the C build waits only for the first: host/ with
# its dependencies (numpy: what tools/gen_seq_tables.py imports), then the
# extras, while the C code compiles. The second waits for the tables
# (below): should an extra want another numpy, pip replaces it only once
# nothing reads it.
VENV_BASE := $(VENV)/.stamp-base

$(VENV_BASE): host/pyproject.toml
	@python3 -c 'import ensurepip' 2>/dev/null || tools/install-deps.sh python3-venv
	@test -x $(PY) || python3 -m venv $(VENV)
	@echo "pip: installing host/ into $(VENV) (log: $(VENV)/pip.log)"
	@{ $(PY) -m pip install --upgrade pip && $(PY) -m pip install -e host; } \
	    > $(VENV)/pip.log 2>&1 || { tail -30 $(VENV)/pip.log; exit 1; }
	@touch $@

$(VENV)/.stamp: $(VENV_BASE)
	@echo "pip: installing the extras of host/ into $(VENV) (log: $(VENV)/pip.log)"
	@$(PY) -m pip install -e 'host[all]' >> $(VENV)/pip.log 2>&1 || { tail -30 $(VENV)/pip.log; exit 1; }
	@touch $@

venv: $(VENV)/.stamp

# ---------------------------------------------------------------- core
TABLE_SRC := $(BUILD)/gen/plim_seq_polys.c $(BUILD)/gen/plim_seq16_table.c
TABLE_OBJ := $(patsubst $(BUILD)/gen/%.c,$(BUILD)/obj/gen/%.o,$(TABLE_SRC))

$(TABLE_SRC) &: tools/gen_seq_tables.py host/plim/sequence.py | $(VENV_BASE)
	$(PY) tools/gen_seq_tables.py $(BUILD)/gen

# the extras after the tables (the python section above)
$(VENV)/.stamp: | $(TABLE_SRC)

CMD.core = $(CC) $(CFLAGS_CORE) $(CFLAGS)

$(CORE_SRC_OBJ): $(BUILD)/obj/%.o: %.c $(call flags,core) | $(BUILD)/gen/plim_registers.h
	@mkdir -p $(@D)
	$(CMD.core) $(DEPFLAGS) -c $< -o $@

$(GEN_OBJ): $(BUILD)/obj/gen/%.o: $(BUILD)/gen/%.c $(call flags,core)
	@mkdir -p $(@D)
	$(CMD.core) $(DEPFLAGS) -c $< -o $@

# the default tape's initialised state, written by the core's own code
GEN_SEQ_CONST := $(BUILD)/gen/gen-seq-const
$(GEN_SEQ_CONST): tools/gen_seq_const.c $(BUILD)/obj/firmware/src/seq/seq.o \
                  $(BUILD)/obj/firmware/src/error.o $(TABLE_OBJ) $(call flags,core)
	$(CMD.core) $(DEPFLAGS) $< $(filter %.o,$^) -o $@

$(BUILD)/gen/plim_seq_default.c: $(GEN_SEQ_CONST)
	$(GEN_SEQ_CONST) > $@.tmp && mv $@.tmp $@

$(BUILD)/lib/libplim.a: $(CORE_OBJ)
	@mkdir -p $(@D)
	rm -f $@ && ar rcs $@ $^

$(BUILD)/lib/libplim.so: $(CORE_OBJ)
	@mkdir -p $(@D)
	$(CC) -shared -o $@ $^

CMD.bench = $(CC) $(CSTD) $(WARN) -O2 -Ifirmware/include -Ifirmware/device $(CFLAGS)

$(BUILD)/bin/plim-bench: tools/bench/plim_bench.c $(BUILD)/lib/libplim.a $(call flags,bench)
	@mkdir -p $(@D)
	$(CMD.bench) $(DEPFLAGS) $< $(BUILD)/lib/libplim.a -o $@

BOARD_CFLAGS := $(CSTD) $(WARN) -O2 -Ifirmware/include -Ifirmware/device
CMD.detect = $(CC) $(BOARD_CFLAGS) -Ifirmware/board/linux -I$(BUILD)/gen $(PKG_CFLAGS.libcjson) $(CFLAGS)
LIBS.detect = $(PKG_LIBS.libcjson) -lm

$(BUILD)/bin/plim-detect: firmware/board/linux/plim_detect.c $(BUILD)/obj/firmware/board/linux/board_io.o \
                          $(BUILD)/lib/libplim.a $(call flags,detect) | $(BUILD)/gen/plim_registers.h
	@mkdir -p $(@D)
	$(CMD.detect) $(DEPFLAGS) $< $(BUILD)/obj/firmware/board/linux/board_io.o \
	    $(BUILD)/lib/libplim.a $(LIBS.detect) -o $@

DEP_TARGETS += $(CORE_OBJ) $(GEN_SEQ_CONST) $(BUILD)/bin/plim-bench $(BUILD)/bin/plim-detect

# ---------------------------------------------------------------- sensor
# The board layer: every firmware/board/linux/*.c but the two programs'
# mains is a board object; the libcamera source (C++) joins when
# pkg-config finds libcamera (libcamera-dev), unless PLIM_LIBCAMERA=0.
BOARD_DIR := firmware/board/linux
BOARD_MAINS := $(BOARD_DIR)/plim_detect.c $(BOARD_DIR)/sensor_main.c
BOARD_SRC := $(filter-out $(BOARD_MAINS),$(wildcard $(BOARD_DIR)/*.c))
BOARD_OBJ := $(patsubst %.c,$(BUILD)/obj/%.o,$(BOARD_SRC))
BOARD_PKGS := libmodbus zlib
BOARD_PKG_CFLAGS := $(foreach p,$(BOARD_PKGS),$(PKG_CFLAGS.$(p)))
BOARD_PKG_LIBS := $(foreach p,$(BOARD_PKGS),$(PKG_LIBS.$(p)))
HAVE_LIBCAMERA := $(if $(filter 0,$(PLIM_LIBCAMERA)),0,$(or $(PKG_FOUND.libcamera),0))
CAMERA_OBJ := $(BUILD)/obj/$(BOARD_DIR)/source_libcamera.o
ifeq ($(HAVE_LIBCAMERA),1)
BOARD_DEFS := -DPLIM_HAVE_LIBCAMERA=1
BOARD_CAMERA := $(CAMERA_OBJ) $(PKG_LIBS.libcamera) -lstdc++
endif
# generated headers of the board code: made before its first compile
BOARD_GEN_HDR := $(BUILD)/gen/plim_registers.h
CMD.board = $(CC) $(BOARD_CFLAGS) -D_GNU_SOURCE -I$(BOARD_DIR) -I$(BUILD)/gen $(BOARD_DEFS) \
            $(BOARD_PKG_CFLAGS) $(CFLAGS)
BOARD_LIBS = $(BOARD_CAMERA) $(BUILD)/lib/libplim.a $(BOARD_PKG_LIBS) -lpthread -lm

# the register map: one table, three products (C header, Python module, docs)
REG_DEF := firmware/registers.toml
$(BUILD)/gen/plim_registers.h host/plim/registers.py docs/registers.md &: $(REG_DEF) tools/gen_registers.py
	@mkdir -p $(BUILD)/gen
	python3 tools/gen_registers.py $(REG_DEF) --c $(BUILD)/gen/plim_registers.h \
	    --py host/plim/registers.py --md docs/registers.md

$(BOARD_OBJ): $(BUILD)/obj/$(BOARD_DIR)/%.o: $(BOARD_DIR)/%.c $(call flags,board) | $(BOARD_GEN_HDR)
	@mkdir -p $(@D)
	$(CMD.board) $(DEPFLAGS) -c $< -o $@

CMD.camera = $(CXX) -std=c++17 -O2 -Wall -Wextra -Werror -I$(BOARD_DIR) $(PKG_CFLAGS.libcamera) $(CXXFLAGS)

$(CAMERA_OBJ): $(BOARD_DIR)/source_libcamera.cpp $(call flags,camera)
	@mkdir -p $(@D)
	$(CMD.camera) $(DEPFLAGS) -c $< -o $@

CMD.sensor = $(CMD.board)
LIBS.sensor = $(BOARD_LIBS)

$(BUILD)/bin/plim-sensor: $(BOARD_DIR)/sensor_main.c $(BOARD_OBJ) $(filter %.o,$(BOARD_CAMERA)) \
                          $(BUILD)/lib/libplim.a $(call flags,sensor) | $(BOARD_GEN_HDR)
	@mkdir -p $(@D)
	$(CMD.sensor) $(DEPFLAGS) $< $(BOARD_OBJ) $(LIBS.sensor) -o $@

# board tests (tests/firmware/test_board_*.c) link the board objects
TEST_BOARD_BIN := $(filter $(BUILD)/tests/test_board_%,$(TEST_BIN))
CMD.test-board = $(CMD.board) -DPLIM_FRAMES='"$(CURDIR)/tests/modbus_frames.txt"' $(PKG_CFLAGS.cmocka)
LIBS.test-board = $(PKG_LIBS.cmocka) $(BOARD_LIBS)

$(TEST_BOARD_BIN): $(BUILD)/tests/%: tests/firmware/%.c $(BOARD_OBJ) $(filter %.o,$(BOARD_CAMERA)) \
                   $(BUILD)/lib/libplim.a $(call flags,test-board) | $(BOARD_GEN_HDR)
	@mkdir -p $(@D)
	$(CMD.test-board) $(DEPFLAGS) $< $(BOARD_OBJ) $(LIBS.test-board) -o $@

DEP_TARGETS += $(BOARD_OBJ) $(CAMERA_OBJ) $(BUILD)/bin/plim-sensor $(TEST_BOARD_BIN)

# ---------------------------------------------------------------- tests
TEST_CORE_BIN := $(filter-out $(TEST_BOARD_BIN),$(TEST_BIN))
CMD.test = $(CC) $(CSTD) $(WARN) -O2 $(CORE_INC) \
           -DPLIM_GOLDEN='"$(CURDIR)/tests/firmware/golden/det_cases.txt"' $(PKG_CFLAGS.cmocka) $(CFLAGS)
LIBS.test = $(BUILD)/lib/libplim.a $(PKG_LIBS.cmocka) -lm

$(TEST_CORE_BIN): $(BUILD)/tests/%: tests/firmware/%.c $(BUILD)/lib/libplim.a $(call flags,test)
	@mkdir -p $(@D)
	$(CMD.test) $(DEPFLAGS) $< $(LIBS.test) -o $@

DEP_TARGETS += $(TEST_CORE_BIN)

# ---------------------------------------------------------------- Cortex-M7
# The core, the device layer and the generated tables with the board's
# compiler, into build/arm; then a board's image linked from them
# (build/arm/img): tools/size_board.c, what a microcontroller board calls,
# with newlib (nosys specs), without its start-up files (-nostartfiles: the
# board's own reset handler and vector table, tools/size_board.c) and with
# --gc-sections, so that the image holds only
# what the board's entry points reach; once per detector workspace
# (profiles of N = 1024 and 4096 samples), with a linker map each. The
# device layer has its own formatter (firmware/device/text.c) and calls no
# printf; should one come back, the board links newlib's integer-only one
# (snprintf resolved to sniprintf), and the _fullprintf image, which links
# the default one, shows the difference (none today). tools/size.sh reads the
# objects (the per-object sum of earlier reports), the images and their
# maps, the structs (tools/size_structs.c) and the call graph
# (-fcallgraph-info) of the one build.
ARM := $(BUILD)/arm
ARM_OBJ := $(patsubst %.c,$(ARM)/obj/%.o,$(CORE_SRC)) \
           $(patsubst $(BUILD)/gen/%.c,$(ARM)/obj/gen/%.o,$(GEN_SRC))
ARM_STRUCTS := $(ARM)/obj/structs.o
ARM_IMG := $(ARM)/img
ARM_BOARD_N := 1024 4096
ARM_BOARD_OBJ := $(foreach n,$(ARM_BOARD_N),$(ARM_IMG)/board_$(n).o)
ARM_IMAGES := $(foreach n,$(ARM_BOARD_N),$(ARM_IMG)/board_$(n).elf) $(ARM_IMG)/board_1024_fullprintf.elf
CMD.arm-link = $(ARM_CC) -mcpu=cortex-m7 -mthumb -Os --specs=nosys.specs -nostartfiles -Wl,--gc-sections \
               -Wl,-e,board_reset -Wl,--defsym=board_data_load=__data_start
ARM_PRINTF_INT := -Wl,--defsym=snprintf=sniprintf
LIBS.arm-link = $(ARM_PRINTF_INT)
CMD.arm = $(ARM_CC) $(ARM_FLAGS) -std=c11 -Wall -Wextra -Werror -fstack-usage -fcallgraph-info=su \
          $(CORE_INC)

$(filter-out $(ARM)/obj/gen/%,$(ARM_OBJ)): $(ARM)/obj/%.o: %.c $(call flags,arm,$(ARM)) \
        | deps-size $(BUILD)/gen/plim_registers.h
	@mkdir -p $(@D)
	$(CMD.arm) $(DEPFLAGS) -c $< -o $@

$(filter $(ARM)/obj/gen/%,$(ARM_OBJ)): $(ARM)/obj/gen/%.o: $(BUILD)/gen/%.c $(call flags,arm,$(ARM)) | deps-size
	@mkdir -p $(@D)
	$(CMD.arm) $(DEPFLAGS) -c $< -o $@

$(ARM_STRUCTS): tools/size_structs.c $(call flags,arm,$(ARM)) | deps-size $(BUILD)/gen/plim_registers.h
	@mkdir -p $(@D)
	$(CMD.arm) $(DEPFLAGS) -c $< -o $@

$(ARM_BOARD_OBJ): $(ARM_IMG)/board_%.o: tools/size_board.c $(call flags,arm,$(ARM)) \
        | deps-size $(BUILD)/gen/plim_registers.h
	@mkdir -p $(@D)
	$(CMD.arm) -DBOARD_N=$*u $(DEPFLAGS) -c $< -o $@

$(foreach n,$(ARM_BOARD_N),$(ARM_IMG)/board_$(n).elf): $(ARM_IMG)/board_%.elf: $(ARM_IMG)/board_%.o \
        $(ARM_OBJ) $(call flags,arm-link,$(ARM))
	$(CMD.arm-link) $(ARM_PRINTF_INT) -Wl,-Map=$(@:.elf=.map) $< $(ARM_OBJ) -o $@

$(ARM_IMG)/board_1024_fullprintf.elf: $(ARM_IMG)/board_1024.o $(ARM_OBJ) $(call flags,arm-link,$(ARM))
	$(CMD.arm-link) -Wl,-Map=$(@:.elf=.map) $< $(ARM_OBJ) -o $@

DEP_TARGETS += $(ARM_OBJ) $(ARM_STRUCTS) $(ARM_BOARD_OBJ)

# The instructions the Cortex-M7 build executes per profile
# (tools/arm_count.py, part of make size): tools/arm_count.c linked with
# the core's objects above and run under qemu-arm (linux-user) with the
# counting plugin tools/qemu_count.c, a shared object for the host's qemu.
ARM_COUNT := $(ARM)/count
ARM_COUNT_ELF := $(ARM_COUNT)/arm-count.elf
ARM_COUNT_PLUGIN := $(ARM_COUNT)/libqemu_count.so
ARM_CORE_OBJ := $(filter $(ARM)/obj/firmware/src/% $(ARM)/obj/gen/%,$(ARM_OBJ))
CMD.arm-count = $(ARM_CC) $(ARM_FLAGS) -std=c11 -Wall -Wextra -Werror $(CORE_INC)
CMD.arm-count-link = $(ARM_CC) -mcpu=cortex-m7 -mthumb -Os -nostartfiles --specs=nosys.specs \
                     -Wl,--gc-sections -Wl,-e,_start
CMD.qemu-plugin = $(CC) $(CSTD) $(WARN) -O2 -fPIC -shared

$(ARM_COUNT)/arm_count.o: tools/arm_count.c $(call flags,arm-count,$(ARM)) \
        | deps-size $(BUILD)/gen/plim_registers.h
	@mkdir -p $(@D)
	$(CMD.arm-count) $(DEPFLAGS) -c $< -o $@

$(ARM_COUNT_ELF): $(ARM_COUNT)/arm_count.o $(ARM_CORE_OBJ) $(call flags,arm-count-link,$(ARM))
	$(CMD.arm-count-link) $< $(ARM_CORE_OBJ) -o $@

$(ARM_COUNT_PLUGIN): tools/qemu_count.c tools/qemu_plugin_api.h $(call flags,qemu-plugin,$(ARM)) \
        | deps-size
	@mkdir -p $(@D)
	$(CMD.qemu-plugin) $< -o $@

# where the instructions go, per function (a development aid, built on
# demand: tools/dev/arm_profile.py)
$(ARM_COUNT)/libqemu_prof.so: tools/dev/qemu_prof.c tools/qemu_plugin_api.h \
        $(call flags,qemu-plugin,$(ARM)) | deps-size
	@mkdir -p $(@D)
	$(CMD.qemu-plugin) $< -o $@

DEP_TARGETS += $(ARM_COUNT)/arm_count.o

# Hardening (mk/hardening.mk): more test programs, each printing TAP like
# the cmocka tests (sanitizer builds, linters, fuzz smoke runs); those in
# TEST_ALONE_BIN use every processor themselves and run by themselves.
TEST_EXTRA_BIN :=
TEST_EXTRA_DEPS :=
TEST_ALONE_BIN :=
-include mk/hardening.mk

# the core must build for the Cortex-M7 without any soft-float helper;
# run_tests.py runs the programs, then pytest, one job per processor
test: all $(TEST_BIN) size $(TEST_EXTRA_DEPS)
	$(PY) tools/run_tests.py --build $(BUILD) --jobs $(JOBS) $(addprefix --alone ,$(TEST_ALONE_BIN)) \
	    $(TEST_BIN) $(TEST_EXTRA_BIN)

# ---------------------------------------------------------------- jobs
demo: all
	@tools/demo.sh

bench: all
	@rc=0; \
	$(BUILD)/bin/plim-bench seq || rc=1; \
	$(PY) tools/bench_detector.py --out $(BUILD)/bench || rc=1; \
	$(PY) tools/bench_tracking.py --out $(BUILD)/bench || rc=1; \
	$(PY) tools/bench_sensor.py --json $(BUILD)/bench/sensor.json || rc=1; \
	$(PY) tools/bench_soak.py --json $(BUILD)/bench/soak.json || rc=1; \
	$(PY) tools/bench_bus.py --json $(BUILD)/bench/bus.json || rc=1; \
	if [ $$rc -ne 0 ]; then echo "make bench: a benchmark goal failed (figures above)"; fi; \
	exit $$rc

size: $(ARM_OBJ) $(ARM_STRUCTS) $(ARM_IMAGES) $(ARM_COUNT_ELF) $(ARM_COUNT_PLUGIN) | $(VENV)/.stamp
	@ARM_CC=$(ARM_CC) tools/size.sh $(foreach n,$(ARM_BOARD_N),--image $(n)=$(ARM_IMG)/board_$(n).elf) \
	    --image-fullprintf $(ARM_IMG)/board_1024_fullprintf.elf $(ARM) $(ARM_STRUCTS) $(ARM_OBJ)
	@$(PY) tools/arm_count.py --elf $(ARM_COUNT_ELF) --plugin $(ARM_COUNT_PLUGIN)

# On the board: the sensor as a systemd service (DESTDIR for staging).
PREFIX ?= /usr/local
SYSTEMD_DIR ?= /etc/systemd/system
install: $(BUILD)/bin/plim-sensor $(BUILD)/bin/plim-detect
	install -d $(DESTDIR)$(PREFIX)/bin $(DESTDIR)$(SYSTEMD_DIR) $(DESTDIR)/etc/default \
	    $(DESTDIR)$(PREFIX)/share/doc/plim
	install -m 755 $(BUILD)/bin/plim-sensor $(BUILD)/bin/plim-detect $(DESTDIR)$(PREFIX)/bin/
	sed -e 's|@BINDIR@|$(PREFIX)/bin|g' -e 's|@DOCDIR@|$(PREFIX)/share/doc/plim|g' \
	    $(BOARD_DIR)/plim-sensor.service > $(DESTDIR)$(SYSTEMD_DIR)/plim-sensor.service
	test -e $(DESTDIR)/etc/default/plim-sensor || \
	    install -m 644 $(BOARD_DIR)/plim-sensor.default $(DESTDIR)/etc/default/plim-sensor
	install -m 644 docs/sensor.md docs/registers.md $(DESTDIR)$(PREFIX)/share/doc/plim/
	@echo "installed; then: systemctl daemon-reload && systemctl enable --now plim-sensor"

clean:
	rm -rf $(BUILD)

# ---------------------------------------------------------------- headers
-include $(addsuffix .d,$(basename $(DEP_TARGETS)))
