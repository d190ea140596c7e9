# Pure-C unit tests of the core (no Python).
CC      ?= cc
CFLAGS  := -std=c99 -O1 -g -ffp-contract=off -Wall -Wextra -Wconversion -Werror -pedantic -I..
BUILD   := build
CORE    := $(filter-out ../hd_version.c,$(wildcard ../*.c)) ../hd_version.c
TESTS   := $(patsubst %.c,$(BUILD)/%,$(wildcard test_*.c))

.PHONY: run
run: $(TESTS)
	@for t in $(TESTS); do ./$$t || exit 1; done
	@echo "C tests: $(words $(TESTS)) binaries passed"

$(BUILD)/%: %.c $(CORE) $(wildcard ../*.h) $(wildcard *.h)
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS) -o $@ $< $(CORE) -lm
