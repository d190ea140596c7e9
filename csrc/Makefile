# ECU rules for the core: strict C99 compile (float and double builds) and, once the
# objects are linked together, no symbol outside libm and mem*.
CC      ?= cc
LD      ?= ld
CFLAGS  := -std=c99 -O2 -ffp-contract=off -Wall -Wextra -Wconversion -Werror -pedantic -Wvla
SRCS    := $(wildcard *.c)
BUILD   := test/build/lint
ALLOWED := '^(mem(cpy|set|move|cmp)|sqrtf?|fabsf?|fminf?|fmaxf?|floorf?)$$'

.PHONY: lint
lint:
	@mkdir -p $(BUILD)/f $(BUILD)/d
	@bad=$$(grep -h '^[[:space:]]*#[[:space:]]*include[[:space:]]*<' *.c *.h | grep -v -E '<(stdint|stdbool|stddef|string|math)\.h>'); \
	if [ -n "$$bad" ]; then echo "csrc: forbidden includes: $$bad"; exit 1; fi
	@for s in $(SRCS); do $(CC) $(CFLAGS) -c $$s -o $(BUILD)/f/$${s%.c}.o || exit 1; \
	  $(CC) $(CFLAGS) -DHD_REAL_DOUBLE -c $$s -o $(BUILD)/d/$${s%.c}.o || exit 1; done
	@for v in f d; do $(LD) -r -o $(BUILD)/core_$$v.o $(BUILD)/$$v/*.o || exit 1; \
	  bad=$$(nm -u $(BUILD)/core_$$v.o | awk 'NF==2{print $$2}' | grep -v -E $(ALLOWED) | sort -u); \
	  if [ -n "$$bad" ]; then echo "csrc ($$v): symbols outside libm/mem*: $$bad"; exit 1; fi; \
	  echo "csrc ($$v): undefined symbols: $$(nm -u $(BUILD)/core_$$v.o | awk 'NF==2{print $$2}' | sort -u | tr '\n' ' ')"; done
	@objdump -h $(BUILD)/core_f.o | awk '$$2 ~ /^\.(data|bss)$$/ && $$3 !~ /^0+$$/ {bad=1; print "csrc: writable global data in " $$2} END {exit bad}'
	@echo "csrc lint: $(words $(SRCS)) files clean (strict C99 and -Wvla, float and double, includes only stdint/stdbool/stddef/string/math, only libm/mem* referenced, no writable globals)"
