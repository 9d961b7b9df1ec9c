# PLIM absolute linear encoder - top-level build.
#
#   make         install what is missing, build firmware (host) and .venv
#   make test    every suite; ends with "N passed, N failed"
#   make demo    the main job (see README.md)
#   make bench   benchmarks (figures go into docs/)
#   make size    the core cross-compiled for Cortex-M7: flash and RAM
#   make clean   remove build/ (keeps .venv)

SHELL := /bin/bash
.DEFAULT_GOAL := all

BUILD := build
VENV := .venv
PY := $(VENV)/bin/python
PLIM := $(VENV)/bin/plim

CC := gcc
WARN := -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Werror
CSTD := -std=c11
CFLAGS_CORE := $(CSTD) $(WARN) -O2 -fPIC -Ifirmware/include -Ifirmware/src -Ifirmware/src/seq -Ifirmware/src/det
ARM_CC := arm-none-eabi-gcc
ARM_FLAGS := -mcpu=cortex-m7 -mthumb -Os -ffunction-sections -fdata-sections

# Debian packages: what building and testing need.
DEPS_BUILD := gcc g++ make pkg-config libcmocka-dev libcjson-dev poppler-utils \
              libmodbus-dev zlib1g-dev libcamera-dev socat mbpoll
DEPS_SIZE := gcc-arm-none-eabi libnewlib-arm-none-eabi

# ---------------------------------------------------------------- sources
CORE_SRC := $(wildcard firmware/src/*.c firmware/src/*/*.c)
GEN_SRC := $(BUILD)/gen/plim_seq_polys.c $(BUILD)/gen/plim_seq16_table.c \
           $(BUILD)/gen/plim_seq_default.c
CORE_OBJ := $(patsubst %.c,$(BUILD)/obj/%.o,$(CORE_SRC)) \
            $(patsubst $(BUILD)/gen/%.c,$(BUILD)/obj/gen/%.o,$(GEN_SRC))
CORE_HDR := $(wildcard firmware/include/plim/*.h firmware/src/*.h firmware/src/*/*.h)

TEST_SRC := $(wildcard tests/firmware/test_*.c)
TEST_BIN := $(patsubst tests/firmware/%.c,$(BUILD)/tests/%,$(TEST_SRC))

.PHONY: all deps firmware venv test demo bench size clean install

all: deps venv firmware

deps:
	@tools/install-deps.sh $(DEPS_BUILD)

firmware: $(BUILD)/lib/libplim.a $(BUILD)/lib/libplim.so $(BUILD)/bin/plim-bench \
          $(BUILD)/bin/plim-detect $(BUILD)/bin/plim-sensor

# ---------------------------------------------------------------- python
$(VENV)/.stamp: host/pyproject.toml
	@python3 -c 'import ensurepip' 2>/dev/null || tools/install-deps.sh python3-venv
	@test -x $(PY) || python3 -m venv $(VENV)
	@echo "pip: installing host/ with its extras into $(VENV) (log: $(VENV)/pip.log)"
	@{ $(PY) -m pip install --upgrade pip && $(PY) -m pip install -e 'host[all]'; } \
	    > $(VENV)/pip.log 2>&1 || { tail -30 $(VENV)/pip.log; exit 1; }
	@touch $@

venv: $(VENV)/.stamp

# ---------------------------------------------------------------- core
TABLE_SRC := $(BUILD)/gen/plim_seq_polys.c $(BUILD)/gen/plim_seq16_table.c

$(TABLE_SRC) &: tools/gen_seq_tables.py host/plim/sequence.py | $(VENV)/.stamp
	$(PY) tools/gen_seq_tables.py $(BUILD)/gen

# the default tape's initialised state, written by the core's own code
$(BUILD)/gen/plim_seq_default.c: tools/gen_seq_const.c firmware/src/seq/seq.c firmware/src/error.c \
                                 $(TABLE_SRC) $(CORE_HDR)
	$(CC) $(CFLAGS_CORE) tools/gen_seq_const.c firmware/src/seq/seq.c firmware/src/error.c \
	    $(TABLE_SRC) -o $(BUILD)/gen/gen-seq-const
	$(BUILD)/gen/gen-seq-const > $@.tmp && mv $@.tmp $@

$(BUILD)/obj/%.o: %.c $(CORE_HDR)
	@mkdir -p $(dir $@)
	$(CC) $(CFLAGS_CORE) -c $< -o $@

$(BUILD)/obj/gen/%.o: $(BUILD)/gen/%.c $(CORE_HDR)
	@mkdir -p $(dir $@)
	$(CC) $(CFLAGS_CORE) -c $< -o $@

$(BUILD)/lib/libplim.a: $(CORE_OBJ)
	@mkdir -p $(dir $@)
	rm -f $@ && ar rcs $@ $^

$(BUILD)/lib/libplim.so: $(CORE_OBJ)
	@mkdir -p $(dir $@)
	$(CC) -shared -o $@ $^

$(BUILD)/bin/plim-bench: tools/bench/plim_bench.c $(BUILD)/lib/libplim.a $(CORE_HDR)
	@mkdir -p $(dir $@)
	$(CC) $(CSTD) $(WARN) -O2 -Ifirmware/include $< $(BUILD)/lib/libplim.a -o $@

BOARD_CFLAGS := $(CSTD) $(WARN) -O2 -Ifirmware/include

$(BUILD)/bin/plim-detect: firmware/board/linux/plim_detect.c $(BUILD)/obj/firmware/board/linux/board_io.o \
                          $(BUILD)/lib/libplim.a $(CORE_HDR)
	@mkdir -p $(dir $@)
	$(CC) $(BOARD_CFLAGS) -Ifirmware/board/linux $$(pkg-config --cflags libcjson) $< \
	    $(BUILD)/obj/firmware/board/linux/board_io.o $(BUILD)/lib/libplim.a \
	    $$(pkg-config --libs libcjson) -lm -o $@

# ---------------------------------------------------------------- sensor
# The board layer: every firmware/board/linux/*.c but the two programs'
# mains is a board object; the libcamera source (C++) joins when
# libcamera-dev is installed (pkg-config libcamera).
BOARD_DIR := firmware/board/linux
BOARD_MAINS := $(BOARD_DIR)/plim_detect.c $(BOARD_DIR)/sensor_main.c
BOARD_SRC := $(filter-out $(BOARD_MAINS),$(wildcard $(BOARD_DIR)/*.c))
BOARD_OBJ := $(patsubst %.c,$(BUILD)/obj/%.o,$(BOARD_SRC))
BOARD_HDR := $(wildcard $(BOARD_DIR)/*.h) $(BUILD)/gen/plim_registers.h
BOARD_PKGS := libmodbus zlib
HAVE_LIBCAMERA := $(shell pkg-config --exists libcamera 2>/dev/null && echo 1)
ifeq ($(HAVE_LIBCAMERA),1)
BOARD_OBJ += $(BUILD)/obj/$(BOARD_DIR)/source_libcamera.o
BOARD_DEFS := -DPLIM_HAVE_LIBCAMERA=1
BOARD_LINK := $(shell pkg-config --libs libcamera) -lstdc++
endif
BOARD_CFLAGS_ALL = $(BOARD_CFLAGS) -D_GNU_SOURCE -I$(BOARD_DIR) -I$(BUILD)/gen $(BOARD_DEFS) \
                   $$(pkg-config --cflags $(BOARD_PKGS))
BOARD_LIBS = $(BUILD)/lib/libplim.a $$(pkg-config --libs $(BOARD_PKGS)) $(BOARD_LINK) -lpthread -lm

# the register map: one table, three products (C header, Python module, docs)
REG_DEF := firmware/registers.toml
$(BUILD)/gen/plim_registers.h host/plim/registers.py docs/registers.md &: $(REG_DEF) tools/gen_registers.py
	@mkdir -p $(BUILD)/gen
	python3 tools/gen_registers.py $(REG_DEF) --c $(BUILD)/gen/plim_registers.h \
	    --py host/plim/registers.py --md docs/registers.md

$(BUILD)/obj/$(BOARD_DIR)/%.o: $(BOARD_DIR)/%.c $(BOARD_HDR) $(CORE_HDR)
	@mkdir -p $(dir $@)
	$(CC) $(BOARD_CFLAGS_ALL) -c $< -o $@

$(BUILD)/obj/$(BOARD_DIR)/source_libcamera.o: $(BOARD_DIR)/source_libcamera.cpp $(BOARD_HDR)
	@mkdir -p $(dir $@)
	g++ -std=c++17 -O2 -Wall -Wextra -Werror -I$(BOARD_DIR) $$(pkg-config --cflags libcamera) \
	    -c $< -o $@

$(BUILD)/bin/plim-sensor: $(BOARD_DIR)/sensor_main.c $(BOARD_OBJ) $(BUILD)/lib/libplim.a $(BOARD_HDR) $(CORE_HDR)
	@mkdir -p $(dir $@)
	$(CC) $(BOARD_CFLAGS_ALL) $< $(BOARD_OBJ) $(BOARD_LIBS) -o $@

# board tests (tests/firmware/test_board_*.c) link the board objects
$(BUILD)/tests/test_board_%: tests/firmware/test_board_%.c $(BOARD_OBJ) $(BUILD)/lib/libplim.a $(BOARD_HDR) $(CORE_HDR)
	@mkdir -p $(dir $@)
	$(CC) $(BOARD_CFLAGS_ALL) -DPLIM_FRAMES='"$(CURDIR)/tests/modbus_frames.txt"' $< $(BOARD_OBJ) \
	    $$(pkg-config --cflags --libs cmocka) $(BOARD_LIBS) -o $@

# ---------------------------------------------------------------- tests
$(BUILD)/tests/%: tests/firmware/%.c $(BUILD)/lib/libplim.a $(CORE_HDR)
	@mkdir -p $(dir $@)
	$(CC) $(CSTD) $(WARN) -O2 -Ifirmware/include -Ifirmware/src -Ifirmware/src/seq -Ifirmware/src/det \
	    -DPLIM_GOLDEN='"$(CURDIR)/tests/firmware/golden/det_cases.txt"' $< \
	    $(BUILD)/lib/libplim.a $$(pkg-config --cflags --libs cmocka) -lm -o $@

# Hardening (mk/hardening.mk): more test programs, each printing TAP like
# the cmocka tests (sanitizer builds, linters, fuzz smoke runs).
TEST_EXTRA_BIN :=
TEST_EXTRA_DEPS :=
-include mk/hardening.mk

# the core must build for the Cortex-M7 without any soft-float helper
test: all $(TEST_BIN) size $(TEST_EXTRA_DEPS)
	$(PY) tools/run_tests.py --build $(BUILD) $(TEST_BIN) $(TEST_EXTRA_BIN)

# ---------------------------------------------------------------- jobs
demo: all
	@tools/demo.sh

bench: all
	@rc=0; \
	$(BUILD)/bin/plim-bench seq || rc=1; \
	$(PY) tools/bench_detector.py --out $(BUILD)/bench || rc=1; \
	$(PY) tools/bench_sensor.py --json $(BUILD)/bench/sensor.json || rc=1; \
	$(PY) tools/bench_soak.py --json $(BUILD)/bench/soak.json || rc=1; \
	if [ $$rc -ne 0 ]; then echo "make bench: a benchmark goal failed (figures above)"; fi; \
	exit $$rc

size: deps $(GEN_SRC)
	@tools/install-deps.sh $(DEPS_SIZE)
	@tools/size.sh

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
