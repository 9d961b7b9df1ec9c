# mk/hardening.mk - sanitizer builds, static analysis and fuzzing
# (docs/reliability.md). Included by the Makefile after its test rules;
# appends to TEST_EXTRA_BIN (programs run_tests.py runs, each printing TAP),
# TEST_ALONE_BIN (those of them that run by themselves: they use every
# processor) and TEST_EXTRA_DEPS (what `make test` builds first).
#
#   make test        also runs: the C suite under ASan+UBSan (build/asan),
#                    the linters (cppcheck, clang-tidy), a fuzz smoke run
#                    (every seed and regression input, then a fixed number of
#                    fuzzing runs per target with seed FUZZ_SMOKE_SEED, each
#                    capped at FUZZ_SMOKE_SECONDS)
#   make asan        only build the sanitizer variant of the C suite
#   make asan-strict the same without the known-finding exclusions, and run it
#   make lint        cppcheck + clang-tidy (TAP)
#   make fuzz-build  the libFuzzer targets (build/fuzz/bin)
#   make fuzz [FUZZ_SECONDS=600] [FUZZ_JOBS=2]
#                    each target for FUZZ_SECONDS; logs with libFuzzer's final
#                    statistics in build/fuzz/<target>.log
#   make fuzz-strict the fuzzers without the known-finding exclusions, on the
#                    regression inputs: names each open finding still there
#
# Nothing here writes into build/obj, build/lib or build/tests: the
# variants live in build/asan/ and build/fuzz/, the linters' caches in
# build/lint/. As in the Makefile, every compile depends on the flags file
# of its flavour (build/asan/flags/, build/fuzz/flags/) and on the headers
# it read (.d files); the generated register header comes first.

DEPS_HARDEN := clang libclang-rt-14-dev clang-tidy cppcheck
HARDEN_JOBS ?= $(shell nproc 2>/dev/null || echo 2)
ASAN := $(BUILD)/asan
FUZZ := $(BUILD)/fuzz

.PHONY: asan asan-strict lint fuzz fuzz-build deps-harden

# the tools, installed through the same script as the build's packages,
# before the first compile or run that needs them
deps-harden:
	@tools/install-deps.sh $(DEPS_HARDEN)

# ---------------------------------------------------------------- known findings
# Undefined behaviour still in the code (docs/reliability.md, "Open
# findings"), left out of the sanitizers as narrowly as each compiler
# allows, so that everything else stays checked: gcc (the ASan suite) per
# file and check (SAN_KNOWN), clang (the fuzzers) per function and check
# (mk/sanitize-known.txt). A property a harness cannot hold yet goes in an
# #ifndef FUZZ_STRICT block of that harness, and FUZZ_KNOWN would then
# leave -DFUZZ_STRICT out of the normal build. Delete an entry with its
# fix; SAN_STRICT=1 (make asan-strict, make fuzz-strict) builds without any
# of them.
# The seven findings of the first runs are fixed: the lists are empty and
# both builds define FUZZ_STRICT. Add an entry only with its open finding
# in docs/reliability.md.
SAN_KNOWN :=
ifdef SAN_STRICT
FUZZ_KNOWN := -DFUZZ_STRICT
else
FUZZ_KNOWN := -DFUZZ_STRICT -fsanitize-ignorelist=mk/sanitize-known.txt
endif

# ---------------------------------------------------------------- sanitizers
# Every tests/firmware/test_*.c again, with the core, the generated tables
# and the board objects rebuilt under -fsanitize=address,undefined (gcc),
# into build/asan. The libcamera object (C++) is left out: no test calls
# it, and source.c provides the stub when PLIM_HAVE_LIBCAMERA is not defined.
# -Wno-error=conversion: gcc 12 reports -Wconversion false positives once
# -fsanitize=shift instruments an expression (mb_server.c: `c ? (uint16_t)x
# : 0u`, clean without the sanitizer); the plain build keeps -Werror for it.
SAN_FLAGS := -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all
ASAN_CFLAGS = $(CSTD) $(WARN) -Wno-error=conversion -O1 -g $(SAN_FLAGS) $(SAN_KNOWN)
ASAN_CORE_OBJ := $(patsubst %.c,$(ASAN)/obj/%.o,$(CORE_SRC)) \
                 $(patsubst $(BUILD)/gen/%.c,$(ASAN)/obj/gen/%.o,$(GEN_SRC))
ASAN_LIB := $(ASAN)/lib/libplim.a
ASAN_BOARD_OBJ := $(patsubst %.c,$(ASAN)/obj/%.o,$(BOARD_SRC))
ASAN_TEST_BIN := $(patsubst tests/firmware/%.c,$(ASAN)/tests/%.asan,$(TEST_SRC))
ASAN_TEST_BOARD_BIN := $(filter $(ASAN)/tests/test_board_%,$(ASAN_TEST_BIN))
CMD.asan = $(CC) $(ASAN_CFLAGS) -fPIC $(CORE_INC)
CMD.asan-board = $(CC) $(ASAN_CFLAGS) -D_GNU_SOURCE -Ifirmware/include -Ifirmware/device -I$(BOARD_DIR) -I$(BUILD)/gen \
                 $(BOARD_PKG_CFLAGS)
# as the Makefile builds them: board tests link the board objects
CMD.asan-test-board = $(CMD.asan-board) -DPLIM_FRAMES='"$(CURDIR)/tests/modbus_frames.txt"' \
                      $(PKG_CFLAGS.cmocka)
LIBS.asan-test-board = $(PKG_LIBS.cmocka) $(ASAN_LIB) $(BOARD_PKG_LIBS) -lpthread -lm
CMD.asan-test = $(CC) $(ASAN_CFLAGS) $(CORE_INC) \
                -DPLIM_GOLDEN='"$(CURDIR)/tests/firmware/golden/det_cases.txt"' $(PKG_CFLAGS.cmocka)
LIBS.asan-test = $(ASAN_LIB) $(PKG_LIBS.cmocka) -lm

# static pattern rules: every target named, so make never has to guess
$(filter-out $(ASAN)/obj/gen/%,$(ASAN_CORE_OBJ)): $(ASAN)/obj/%.o: %.c $(call flags,asan,$(ASAN)) \
        | $(BOARD_GEN_HDR)
	@mkdir -p $(dir $@)
	$(CMD.asan) $(DEPFLAGS) -c $< -o $@

$(filter $(ASAN)/obj/gen/%,$(ASAN_CORE_OBJ)): $(ASAN)/obj/gen/%.o: $(BUILD)/gen/%.c $(call flags,asan,$(ASAN))
	@mkdir -p $(dir $@)
	$(CMD.asan) $(DEPFLAGS) -c $< -o $@

$(ASAN_LIB): $(ASAN_CORE_OBJ)
	@mkdir -p $(dir $@)
	rm -f $@ && ar rcs $@ $^

$(ASAN_BOARD_OBJ): $(ASAN)/obj/$(BOARD_DIR)/%.o: $(BOARD_DIR)/%.c $(call flags,asan-board,$(ASAN)) \
        | $(BOARD_GEN_HDR)
	@mkdir -p $(dir $@)
	$(CMD.asan-board) $(DEPFLAGS) -c $< -o $@

$(ASAN_TEST_BOARD_BIN): $(ASAN)/tests/%.asan: tests/firmware/%.c $(ASAN_BOARD_OBJ) $(ASAN_LIB) \
        $(call flags,asan-test-board,$(ASAN)) | $(BOARD_GEN_HDR)
	@mkdir -p $(dir $@)
	$(CMD.asan-test-board) $(DEPFLAGS) $< $(ASAN_BOARD_OBJ) $(LIBS.asan-test-board) -o $@

$(filter-out $(ASAN_TEST_BOARD_BIN),$(ASAN_TEST_BIN)): $(ASAN)/tests/%.asan: \
        tests/firmware/%.c $(ASAN_LIB) $(call flags,asan-test,$(ASAN))
	@mkdir -p $(dir $@)
	$(CMD.asan-test) $(DEPFLAGS) $< $(LIBS.asan-test) -o $@

DEP_TARGETS += $(ASAN_CORE_OBJ) $(ASAN_BOARD_OBJ) $(ASAN_TEST_BIN)

asan: $(ASAN_TEST_BIN)

# without the known-finding exclusions, into build/asan-strict, run at once
# (fails while an open finding is in the code: that is its purpose)
asan-strict: all
	$(MAKE) --no-print-directory ASAN=$(BUILD)/asan-strict SAN_STRICT=1 asan
	@rc=0; for t in $(patsubst $(ASAN)/%,$(BUILD)/asan-strict/%,$(ASAN_TEST_BIN)); do \
	    CMOCKA_MESSAGE_OUTPUT=TAP $$t || { echo "$$t: exit status $$?"; rc=1; }; done; exit $$rc

# ---------------------------------------------------------------- static analysis
# tools/lint/run_lint.py with .cppcheck, .clang-tidy and
# tools/lint/clang-tidy.supp; a wrapper that run_tests.py can start bare
LINT_RUN := $(BUILD)/lint/run_lint

$(LINT_RUN): mk/hardening.mk
	@mkdir -p $(dir $@)
	@printf '#!/bin/sh\n# generated by mk/hardening.mk\nexec python3 "%s/tools/lint/run_lint.py" --build "%s" --jobs %s "$$@"\n' \
	    "$(CURDIR)" "$(abspath $(BUILD))" "$(HARDEN_JOBS)" > $@
	@chmod +x $@

lint: $(BUILD)/gen/plim_registers.h $(LINT_RUN) | deps-harden
	$(LINT_RUN)

# ---------------------------------------------------------------- fuzzing
# libFuzzer targets (tests/fuzz/fuzz_*.c), clang with
# -fsanitize=fuzzer,address,undefined; the code under test is rebuilt into
# build/fuzz/obj with coverage instrumentation (fuzzer-no-link).
# fuzz_modbus compiles mb_server.c into itself (it reaches the server's
# context), so the board objects here leave mb_server.o out.
FUZZ_CC := clang
FUZZ_SAN := -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer
ifdef SAN_STRICT
# make fuzz-strict: UBSan reports every undefined operation of an input and
# goes on, so that each regression input shows all of its findings
FUZZ_SAN := -fsanitize=address,undefined -fsanitize-recover=undefined -fno-omit-frame-pointer
endif
FUZZ_CFLAGS = $(CSTD) $(WARN) -O1 -g -fsanitize=fuzzer-no-link $(FUZZ_SAN) $(FUZZ_KNOWN)
FUZZ_LINK := -fsanitize=fuzzer $(FUZZ_SAN)
FUZZ_CORE_OBJ := $(patsubst %.c,$(FUZZ)/obj/%.o,$(CORE_SRC)) \
                 $(patsubst $(BUILD)/gen/%.c,$(FUZZ)/obj/gen/%.o,$(GEN_SRC))
FUZZ_LIB := $(FUZZ)/lib/libplim.a
FUZZ_BOARD_OBJ := $(patsubst %.c,$(FUZZ)/obj/%.o,$(filter-out $(BOARD_DIR)/mb_server.c,$(BOARD_SRC)))
FUZZ_TARGETS := fuzz_det fuzz_frame fuzz_modbus fuzz_config
FUZZ_BIN := $(addprefix $(FUZZ)/bin/,$(FUZZ_TARGETS))
FUZZ_SECONDS ?= 600
FUZZ_SMOKE_SECONDS ?= 20
FUZZ_SMOKE_SEED ?= 1
FUZZ_JOBS ?= $(HARDEN_JOBS)
export FUZZ_SMOKE_SECONDS FUZZ_SMOKE_SEED FUZZ_JOBS
CMD.fuzz = $(FUZZ_CC) $(FUZZ_CFLAGS) $(CORE_INC)
CMD.fuzz-board = $(FUZZ_CC) $(FUZZ_CFLAGS) -D_GNU_SOURCE -Ifirmware/include -Ifirmware/device -I$(BOARD_DIR) -I$(BUILD)/gen \
                 $(BOARD_PKG_CFLAGS)
CMD.fuzz-core-bin = $(FUZZ_CC) $(FUZZ_CFLAGS) -Ifirmware/include -Ifirmware/device -I$(BUILD)/gen
LIBS.fuzz-core-bin = $(FUZZ_LIB) $(FUZZ_LINK) -lm
CMD.fuzz-board-bin = $(CMD.fuzz-board)
LIBS.fuzz-board-bin = $(FUZZ_LIB) $(BOARD_PKG_LIBS) -lpthread -lm $(FUZZ_LINK)

# the ignore list is read by clang: a prerequisite like a header
$(filter-out $(FUZZ)/obj/gen/%,$(FUZZ_CORE_OBJ)): $(FUZZ)/obj/%.o: %.c $(call flags,fuzz,$(FUZZ)) \
        mk/sanitize-known.txt | deps-harden $(BOARD_GEN_HDR)
	@mkdir -p $(dir $@)
	$(CMD.fuzz) $(DEPFLAGS) -c $< -o $@

$(filter $(FUZZ)/obj/gen/%,$(FUZZ_CORE_OBJ)): $(FUZZ)/obj/gen/%.o: $(BUILD)/gen/%.c $(call flags,fuzz,$(FUZZ)) \
        mk/sanitize-known.txt | deps-harden
	@mkdir -p $(dir $@)
	$(CMD.fuzz) $(DEPFLAGS) -c $< -o $@

$(FUZZ_LIB): $(FUZZ_CORE_OBJ)
	@mkdir -p $(dir $@)
	rm -f $@ && ar rcs $@ $^

$(FUZZ_BOARD_OBJ): $(FUZZ)/obj/$(BOARD_DIR)/%.o: $(BOARD_DIR)/%.c $(call flags,fuzz-board,$(FUZZ)) \
        mk/sanitize-known.txt | deps-harden $(BOARD_GEN_HDR)
	@mkdir -p $(dir $@)
	$(CMD.fuzz-board) $(DEPFLAGS) -c $< -o $@

$(FUZZ)/bin/fuzz_det $(FUZZ)/bin/fuzz_frame: $(FUZZ)/bin/%: tests/fuzz/%.c $(FUZZ_LIB) \
        $(call flags,fuzz-core-bin,$(FUZZ)) mk/sanitize-known.txt | deps-harden
	@mkdir -p $(dir $@)
	$(CMD.fuzz-core-bin) $(DEPFLAGS) $< $(LIBS.fuzz-core-bin) -o $@

# fuzz_modbus includes mb_server.c: the .d file names it
$(FUZZ)/bin/fuzz_modbus $(FUZZ)/bin/fuzz_config: $(FUZZ)/bin/%: tests/fuzz/%.c $(FUZZ_BOARD_OBJ) $(FUZZ_LIB) \
        $(call flags,fuzz-board-bin,$(FUZZ)) mk/sanitize-known.txt | deps-harden $(BOARD_GEN_HDR)
	@mkdir -p $(dir $@)
	$(CMD.fuzz-board-bin) $(DEPFLAGS) $< $(FUZZ_BOARD_OBJ) $(LIBS.fuzz-board-bin) -o $@

DEP_TARGETS += $(FUZZ_CORE_OBJ) $(FUZZ_BOARD_OBJ) $(FUZZ_BIN)

fuzz-build: $(FUZZ_BIN)

# the fuzzers without the known-finding exclusions (build/fuzz-strict), each
# on its regression inputs: names every input that still fails, i.e. every
# open finding not fixed yet
.PHONY: fuzz-strict
fuzz-strict: all
	$(MAKE) --no-print-directory FUZZ=$(BUILD)/fuzz-strict SAN_STRICT=1 fuzz-build
	python3 tests/fuzz/run_fuzz.py strict --build $(BUILD)/fuzz-strict

# each target for FUZZ_SECONDS (FUZZ_JOBS at a time) on its working corpus
# build/fuzz/corpus/<target> (made from the checked-in seeds and regression
# inputs, kept between runs); logs with libFuzzer's final statistics in
# build/fuzz/<target>.log, a summary in build/fuzz/summary.txt, crashing
# inputs in build/fuzz/artifacts/<target>/ (keep each as a regression
# input: tests/fuzz/regressions/<target>/, docs/reliability.md)
fuzz: $(FUZZ_BIN)
	python3 tests/fuzz/run_fuzz.py fuzz --build $(FUZZ) --seconds $(FUZZ_SECONDS) --jobs $(FUZZ_JOBS)

# the smoke run of `make test`, as a wrapper run_tests.py can start bare
FUZZ_SMOKE := $(FUZZ)/fuzz_smoke

$(FUZZ_SMOKE): mk/hardening.mk
	@mkdir -p $(dir $@)
	@printf '#!/bin/sh\n# generated by mk/hardening.mk\nexec python3 "%s/tests/fuzz/run_fuzz.py" smoke --build "%s" --seconds "$${FUZZ_SMOKE_SECONDS:-%s}" --seed "$${FUZZ_SMOKE_SEED:-%s}" --jobs "$${FUZZ_JOBS:-%s}" "$$@"\n' \
	    "$(CURDIR)" "$(abspath $(FUZZ))" "$(FUZZ_SMOKE_SECONDS)" "$(FUZZ_SMOKE_SEED)" "$(FUZZ_JOBS)" > $@
	@chmod +x $@

# ---------------------------------------------------------------- make test
TEST_EXTRA_DEPS += deps-harden $(ASAN_TEST_BIN) $(BUILD)/gen/plim_registers.h $(LINT_RUN) \
                   $(FUZZ_BIN) $(FUZZ_SMOKE)
TEST_EXTRA_BIN += $(ASAN_TEST_BIN) $(LINT_RUN) $(FUZZ_SMOKE)
# each of these runs HARDEN_JOBS jobs of its own: run_tests.py runs it alone
TEST_ALONE_BIN += $(LINT_RUN) $(FUZZ_SMOKE)

