# Pure-C unit tests of the core (no Python): `make run` builds and runs them all, in the
# float build, plus the float-against-double comparison (test_precision built twice).
CC      ?= cc
CFLAGS  := -std=c99 -O1 -g -ffp-contract=off -Wall -Wextra -Wconversion -Werror -pedantic -Wvla -I..
BUILD   := build
CORE    := $(wildcard ../*.c)
HDRS    := $(wildcard ../*.h) $(wildcard *.h)
UNIT    := $(filter-out test_precision.c,$(wildcard test_*.c))
TESTS   := $(patsubst %.c,$(BUILD)/%,$(UNIT))

# the unit tests run a second time under ASan + UBSan (any finding fails the run)
SAN     := -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer
SANTESTS := $(patsubst %.c,$(BUILD)/san/%,$(UNIT))

.PHONY: run
run: $(TESTS) $(SANTESTS) $(BUILD)/test_precision_f $(BUILD)/test_precision_d $(BUILD)/compare_precision
	@for t in $(TESTS); do ./$$t || exit 1; done
	@for t in $(SANTESTS); do ./$$t > /dev/null || { echo "$$t failed under ASan/UBSan"; exit 1; }; done
	@./$(BUILD)/test_precision_f > $(BUILD)/precision_f.txt
	@./$(BUILD)/test_precision_d > $(BUILD)/precision_d.txt
	@./$(BUILD)/compare_precision $(BUILD)/precision_f.txt $(BUILD)/precision_d.txt
	@echo "C tests: $(words $(TESTS)) unit binaries (plain and under ASan/UBSan) and float-vs-double passed"

$(BUILD)/%: %.c $(CORE) $(HDRS)
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS) -o $@ $< $(CORE) -lm

$(BUILD)/san/%: %.c $(CORE) $(HDRS)
	@mkdir -p $(BUILD)/san
	$(CC) $(CFLAGS) $(SAN) -o $@ $< $(CORE) -lm

$(BUILD)/test_precision_f: test_precision.c $(CORE) $(HDRS)
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS) -o $@ $< $(CORE) -lm

$(BUILD)/test_precision_d: test_precision.c $(CORE) $(HDRS)
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS) -DHD_REAL_DOUBLE -o $@ $< $(CORE) -lm

$(BUILD)/compare_precision: compare_precision.c
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS) -o $@ $< -lm
