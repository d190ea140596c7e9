/* pil_target.h - what the PIL runner needs from the machine it runs on: a cycle clock
 * and a stack probe. On the Cortex-M4F both are real (SysTick, stack painting); on the
 * host (the x86 reference run) they are empty, and the runner prints no budgets.
 *
 * Porting to another board: the SysTick part is the same on every ARMv7-M; only the
 * semihosting (or whatever carries the files) and the linker script change.
 */
#ifndef PIL_TARGET_H
#define PIL_TARGET_H
#include <stdint.h>

#if defined(__arm__)
#define PIL_ON_TARGET 1

/* SysTick, ARMv7-M Architecture Reference Manual B3.3: a 24-bit down counter. */
#define SYST_CSR (*(volatile uint32_t *)0xE000E010u)
#define SYST_RVR (*(volatile uint32_t *)0xE000E014u)
#define SYST_CVR (*(volatile uint32_t *)0xE000E018u)
#define SYST_MASK 0x00FFFFFFu

static inline void pil_clock_start(void)
{
    SYST_RVR = SYST_MASK;
    SYST_CVR = 0u;
    SYST_CSR = 5u; /* ENABLE, CLKSOURCE = processor clock, no interrupt */
}

static inline uint32_t pil_clock_now(void) { return SYST_CVR; }

/* ticks from a to b (the counter counts down and wraps at 24 bits) */
static inline uint32_t pil_clock_ticks(uint32_t a, uint32_t b) { return (a - b) & SYST_MASK; }

/* 2 n instructions (subs + bne per turn): calibrates ticks against instructions. */
static inline void pil_spin(uint32_t n)
{
    __asm volatile("1: subs %0, %0, #1\n\tbne 1b" : "+r"(n) : : "cc");
}

static inline uintptr_t pil_sp(void)
{
    uintptr_t sp;
    __asm volatile("mov %0, sp" : "=r"(sp));
    return sp;
}

#else
#define PIL_ON_TARGET 0
static inline void pil_clock_start(void) {}
static inline uint32_t pil_clock_now(void) { return 0u; }
static inline uint32_t pil_clock_ticks(uint32_t a, uint32_t b) { return a - b; }
static inline void pil_spin(uint32_t n) { (void)n; }
static inline uintptr_t pil_sp(void) { return 0u; }
#endif

#endif
