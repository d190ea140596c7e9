# ECU rules for the core: strict C99 compile and no symbol outside libm and mem*.
CC      ?= cc
CFLAGS  := -std=c99 -O2 -ffp-contract=off -Wall -Wextra -Wconversion -Werror -pedantic
SRCS    := $(wildcard *.c)
BUILD   := test/build/lint

.PHONY: lint
lint:
	@mkdir -p $(BUILD)
	@for s in $(SRCS); do $(CC) $(CFLAGS) -c $$s -o $(BUILD)/$${s%.c}.o || exit 1; done
	@bad=$$(nm -u $(BUILD)/*.o | awk 'NF==2{print $$2}' | grep -v -E '^(mem(cpy|set|move|cmp)|sqrtf?|fabsf?|fminf?|fmaxf?|floorf?)$$' | sort -u); \
	if [ -n "$$bad" ]; then echo "csrc: symbols outside libm/mem*: $$bad"; exit 1; fi
	@echo "csrc lint: $(words $(SRCS)) files clean (strict C99, only libm/mem* referenced)"
