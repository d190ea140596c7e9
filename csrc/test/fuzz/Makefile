# libFuzzer targets under ASan + UBSan (clang: `apt-get install clang libclang-rt-14-dev`).
#   make run FUZZ_SECONDS=60   each target that long, corpus in corpus/<target>/
#   make run FUZZ_RUNS=10000000  each target for that many executions instead
#   New inputs go to build/new/<target>/ (the kept corpus stays as checked in);
#   FUZZ_KEEP=1 adds them to corpus/<target>/ instead, to grow the kept corpus on purpose.
#   make regress               every kept input (corpus/ and crashes/) once: fast, in CI
# A crash leaves its input in crashes/<target>/; keep it there as a regression input.
CLANG   ?= clang
FUZZ_SECONDS ?= 60
# -O2: an execution costs half of -O1's under ASan (fuzz_step 23 000 vs 10 900 per CPU s)
CFLAGS  := -std=c99 -O2 -g -ffp-contract=off -Wall -Wextra -Werror -I../.. -I..
# No trace-cmp: its callbacks took 65 % of fuzz_step's time, and nothing these targets
# read is a magic integer to guess (floats, flags, choices taken modulo, matrix ids by index).
SAN     := -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined \
           -fno-sanitize-coverage=trace-cmp
CORE    := $(wildcard ../../*.c)
HDRS    := $(wildcard ../../*.h) $(wildcard *.h) ../scenario.h ../hd_test_frames.h
TARGETS := fuzz_step fuzz_sampler fuzz_calib
BUILD   := build
BINS    := $(addprefix $(BUILD)/,$(TARGETS))

.PHONY: all run regress check-clang
all: $(BINS)

check-clang:
	@command -v $(CLANG) >/dev/null || { echo "make fuzz needs clang with libFuzzer: apt-get install -y clang libclang-rt-14-dev"; exit 2; }

$(BUILD)/%: %.c $(CORE) $(HDRS) | check-clang
	@mkdir -p $(BUILD)
	$(CLANG) $(CFLAGS) $(SAN) -o $@ $< $(CORE) -lm

run: $(BINS)
	@for t in $(TARGETS); do \
	  mkdir -p corpus/$$t crashes/$$t $(BUILD)/new/$$t; \
	  echo "fuzz: $$t for $(if $(FUZZ_RUNS),$(FUZZ_RUNS) executions,$(FUZZ_SECONDS) s)"; \
	  ./$(BUILD)/$$t $(if $(FUZZ_RUNS),-runs=$(FUZZ_RUNS),-max_total_time=$(FUZZ_SECONDS)) -max_len=4096 -timeout=10 -rss_limit_mb=2048 \
	    -artifact_prefix=crashes/$$t/ -print_final_stats=1 $(if $(FUZZ_KEEP),,$(BUILD)/new/$$t) corpus/$$t 2> $(BUILD)/$$t.log \
	    || { tail -30 $(BUILD)/$$t.log; exit 1; }; \
	  grep -E "stat::number_of_executed_units|stat::peak_rss_mb" $(BUILD)/$$t.log | tr '\n' ' '; echo; \
	done

regress: $(BINS)
	@for t in $(TARGETS); do \
	  mkdir -p corpus/$$t crashes/$$t; \
	  n=$$(find corpus/$$t crashes/$$t -type f | wc -l); \
	  ./$(BUILD)/$$t -runs=0 corpus/$$t crashes/$$t > $(BUILD)/$$t.regress.log 2>&1 \
	    || { tail -30 $(BUILD)/$$t.regress.log; exit 1; }; \
	  echo "fuzz regress: $$t, $$n kept inputs, no finding"; \
	done
