# ECU porting kit: cross build of csrc/ for a Cortex-M4F, processor-in-the-loop on the
# emulated MPS2 AN386 board, budgets and MISRA. `make port-check` (top level) runs `check`.
ARM_CC   ?= arm-none-eabi-gcc
ARM_SIZE ?= arm-none-eabi-size
HOST_CC  ?= cc
QEMU     ?= qemu-system-arm
CPPCHECK ?= cppcheck
PY       ?= ../.venv/bin/python

MCU      := -mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard
# the issue's flag set, plus -O2 and -fno-math-errno (as the cffi build; see docs/porting.md)
WARN     := -std=c99 -ffp-contract=off -Wall -Wextra -Wdouble-promotion -Wconversion -Werror
ARM_CFLAGS  := $(MCU) $(WARN) -O2 -fno-math-errno -ffunction-sections -fdata-sections
HOST_CFLAGS := -std=c99 -O2 -ffp-contract=off -fno-math-errno -Wall -Wextra -Wconversion -Werror

CSRC     := ../csrc
CORE     := $(sort $(wildcard $(CSRC)/*.c))
HDRS     := $(wildcard $(CSRC)/*.h)
BUILD    := build
ARMF     := $(BUILD)/arm/f
ARMD     := $(BUILD)/arm/d
OBJF     := $(patsubst $(CSRC)/%.c,$(ARMF)/%.o,$(CORE))
OBJD     := $(patsubst $(CSRC)/%.c,$(ARMD)/%.o,$(CORE))
PIL_SRC  := pil/pil_runner.c pil/pil_target.h

APT := apt-get update && apt-get install -y --no-install-recommends gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm cppcheck

.PHONY: check tools cross elf host budget misra clean

check: tools cross elf host budget
	@test -x $(PY) || { echo "port-check: no $(PY): run 'make ext' at the top level first"; exit 1; }
	$(PY) pil/pil.py check --build $(BUILD)
	$(PY) misra/misra.py

# Name what is missing and how to get it, before anything is built.
tools:
	@missing=""; \
	for t in $(ARM_CC) $(ARM_SIZE) $(QEMU) $(CPPCHECK) $(HOST_CC); do \
	  command -v $$t >/dev/null 2>&1 || missing="$$missing $$t"; done; \
	if command -v $(ARM_CC) >/dev/null 2>&1 && ! $(ARM_CC) $(MCU) --specs=rdimon.specs -print-file-name=librdimon.a | grep -q /; then \
	  missing="$$missing newlib(librdimon.a)"; fi; \
	if [ -n "$$missing" ]; then \
	  echo "port-check: missing:$$missing"; \
	  echo "port-check: install them (Debian/Ubuntu, as root, about 20 s): $(APT)"; exit 1; fi

# Every file of csrc/ outside csrc/test, float and double, warning-free; the float
# objects also report their stack frames and call graph (for the worst-case stack).
cross: $(OBJF) $(OBJD)
	@echo "cross build: $(words $(CORE)) files of csrc/ for Cortex-M4F, float and double: no warnings"

$(ARMF)/%.o: $(CSRC)/%.c $(HDRS) | $(ARMF)
	$(ARM_CC) $(ARM_CFLAGS) -fstack-usage -fcallgraph-info=su -c $< -o $@

$(ARMD)/%.o: $(CSRC)/%.c $(HDRS) | $(ARMD)
	$(ARM_CC) $(ARM_CFLAGS) -DHD_REAL_DOUBLE -c $< -o $@

$(ARMF) $(ARMD):
	mkdir -p $@

$(BUILD)/startup.o: cortex-m4/startup.c | $(ARMF)
	$(ARM_CC) $(ARM_CFLAGS) -c $< -o $@

$(BUILD)/pil_runner.o: $(PIL_SRC) $(HDRS) | $(ARMF)
	$(ARM_CC) $(ARM_CFLAGS) -I$(CSRC) -Ipil -c $< -o $@

# The board image: startup, runner, core; unused sections dropped, a map for the budgets.
elf: $(BUILD)/pil_runner.elf $(BUILD)/bench_board.elf
$(BUILD)/pil_runner.elf: $(BUILD)/startup.o $(BUILD)/pil_runner.o $(OBJF) cortex-m4/mps2_an386.ld
	$(ARM_CC) $(MCU) --specs=rdimon.specs -nostartfiles -T cortex-m4/mps2_an386.ld \
	  $(BUILD)/startup.o $(BUILD)/pil_runner.o $(OBJF) -lm -Wl,--gc-sections \
	  -Wl,-Map=$(BUILD)/pil_runner.map -o $@
	$(ARM_SIZE) $@

# The x86 benchmark's drive on the board (csrc/test/scenario.h), for the budgets.
$(BUILD)/bench_board.o: pil/bench_board.c pil/pil_target.h $(CSRC)/test/scenario.h $(HDRS) | $(ARMF)
	$(ARM_CC) $(MCU) -std=c99 -ffp-contract=off -O2 -fno-math-errno -Wall -Wextra -Werror \
	  -I$(CSRC) -I$(CSRC)/test -Ipil -c $< -o $@
$(BUILD)/bench_board.elf: $(BUILD)/startup.o $(BUILD)/bench_board.o $(OBJF) cortex-m4/mps2_an386.ld
	$(ARM_CC) $(MCU) --specs=rdimon.specs -nostartfiles -T cortex-m4/mps2_an386.ld \
	  $(BUILD)/startup.o $(BUILD)/bench_board.o $(OBJF) -lm -Wl,--gc-sections -o $@

# The x86 reference: the same runner and core, the flags of the cffi extension.
host: $(BUILD)/pil_runner_host
$(BUILD)/pil_runner_host: $(PIL_SRC) $(CORE) $(HDRS)
	@mkdir -p $(BUILD)
	$(HOST_CC) $(HOST_CFLAGS) -I$(CSRC) -Ipil -o $@ pil/pil_runner.c $(CORE) -lm

# Budget images: every entry point kept, nothing else (pil/budget_main.c); read by pil.py.
budget: $(BUILD)/budget_systems.elf $(BUILD)/budget_node.elf
$(BUILD)/budget_systems.o: pil/budget_main.c $(HDRS) | $(ARMF)
	$(ARM_CC) $(ARM_CFLAGS) -I$(CSRC) -c $< -o $@
$(BUILD)/budget_node.o: pil/budget_main.c $(HDRS) | $(ARMF)
	$(ARM_CC) $(ARM_CFLAGS) -DBUDGET_NODE -I$(CSRC) -c $< -o $@
$(BUILD)/budget_%.elf: $(BUILD)/budget_%.o $(OBJF) cortex-m4/mps2_an386.ld
	$(ARM_CC) $(MCU) -nostartfiles --specs=nosys.specs -T cortex-m4/mps2_an386.ld -Wl,--gc-sections \
	  -Wl,-e,_start -Wl,-Map=$(BUILD)/budget_$*.map -o $@ $< $(OBJF) -lm

misra:
	$(PY) misra/misra.py

clean:
	rm -rf $(BUILD)
