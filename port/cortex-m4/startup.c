/* startup.c - reset and fault handling for the Cortex-M4F of the MPS2 AN386 image
 * (qemu-system-arm -M mps2-an386), with newlib's semihosting library (rdimon).
 *
 * Reset: enable the FPU before any floating-point instruction runs (the core is built
 * with -mfloat-abi=hard, so even a function prologue may save s16..s31), copy .data,
 * zero .bss, open the semihosting standard streams, run constructors, call main and
 * hand its return value to the host as the exit status. Every fault ends the program
 * with status 99 (HardFault, MemManage, BusFault, UsageFault all land here), so a
 * crash on the board is a failed run, not a hang.
 */
#include <stdint.h>
#include <stdlib.h>

/* from mps2_an386.ld */
extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _estack;

extern int main(void);
extern void initialise_monitor_handles(void); /* newlib rdimon: semihosting stdio */
extern void __libc_init_array(void);

void Reset_Handler(void);
void Fault_Handler(void);
void Default_Handler(void);

#define SCB_CPACR (*(volatile uint32_t *)0xE000ED88u)
#define CPACR_CP10_CP11_FULL (0xFu << 20) /* CP10 and CP11 (the FPU): full access */
#define EXIT_FAULT 99

typedef void (*vector_fn)(void);

/* ARMv7-M vector table: initial stack pointer, then the system exceptions 1..15. The
 * PIL harness enables no interrupt, so no device vectors follow. */
__attribute__((section(".isr_vector"), used))
static const vector_fn vector_table[16] = {
    (vector_fn)(uintptr_t)&_estack, /* 0: initial main stack pointer */
    Reset_Handler,                  /* 1: reset */
    Default_Handler,                /* 2: NMI */
    Fault_Handler,                  /* 3: HardFault */
    Fault_Handler,                  /* 4: MemManage */
    Fault_Handler,                  /* 5: BusFault */
    Fault_Handler,                  /* 6: UsageFault */
    0, 0, 0, 0,                     /* 7..10: reserved */
    Default_Handler,                /* 11: SVCall */
    Default_Handler,                /* 12: DebugMonitor */
    0,                              /* 13: reserved */
    Default_Handler,                /* 14: PendSV */
    Default_Handler,                /* 15: SysTick (polled, never enabled as interrupt) */
};

void Fault_Handler(void) { exit(EXIT_FAULT); }

void Default_Handler(void) { exit(EXIT_FAULT); }

void Reset_Handler(void)
{
    const uint32_t *src = &_sidata;
    uint32_t *dst;
    SCB_CPACR |= CPACR_CP10_CP11_FULL;
    __asm volatile("dsb\n\tisb" ::: "memory"); /* the FPU is usable from the next instruction */
    for (dst = &_sdata; dst < &_edata; dst++) {
        *dst = *src++;
    }
    for (dst = &_sbss; dst < &_ebss; dst++) {
        *dst = 0u;
    }
    initialise_monitor_handles();
    __libc_init_array();
    exit(main());
}

/* -nostartfiles leaves out crti.o/crtn.o, whose _init/_fini __libc_init_array calls. */
void _init(void);
void _fini(void);
void _init(void) {}
void _fini(void) {}
