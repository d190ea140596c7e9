/* Linker script for the Arm MPS2+ AN386 image (Cortex-M4F) as qemu-system-arm models it
 * (-M mps2-an386): 4 MiB of SSRAM at 0x00000000 that holds the image and the vector
 * table (standing in for flash), and 4 MiB of SSRAM at 0x20000000 for data, heap and
 * stack. On a real ECU, replace the MEMORY lengths with the part's flash and RAM.
 *
 * Sections: vector table first (the core reads SP and the reset vector at address 0),
 * then code and constants (the calibration and CAN table are const: they stay here),
 * initialised data copied to RAM by startup.c, zeroed .bss, a heap for newlib's stdio
 * (only the PIL harness uses it; the core never allocates) and the stack at the top.
 */
MEMORY
{
    FLASH (rx)  : ORIGIN = 0x00000000, LENGTH = 4M
    RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 4M
}

ENTRY(Reset_Handler)

STACK_SIZE = 0x10000; /* 64 KiB: the PIL harness and newlib; the core needs far less */

SECTIONS
{
    .text :
    {
        KEEP(*(.isr_vector))
        *(.text .text.*)
        *(.rodata .rodata.*)
        KEEP(*(.init))
        KEEP(*(.fini))
        . = ALIGN(4);
        PROVIDE_HIDDEN(__preinit_array_start = .);
        KEEP(*(.preinit_array))
        PROVIDE_HIDDEN(__preinit_array_end = .);
        PROVIDE_HIDDEN(__init_array_start = .);
        KEEP(*(SORT(.init_array.*)))
        KEEP(*(.init_array))
        PROVIDE_HIDDEN(__init_array_end = .);
        PROVIDE_HIDDEN(__fini_array_start = .);
        KEEP(*(SORT(.fini_array.*)))
        KEEP(*(.fini_array))
        PROVIDE_HIDDEN(__fini_array_end = .);
        . = ALIGN(4);
    } > FLASH

    .ARM.exidx :
    {
        *(.ARM.exidx* .gnu.linkonce.armexidx.*)
    } > FLASH

    . = ALIGN(4);
    _sidata = .;

    .data : AT(_sidata)
    {
        . = ALIGN(4);
        _sdata = .;
        *(.data .data.*)
        . = ALIGN(4);
        _edata = .;
    } > RAM

    .bss (NOLOAD) :
    {
        . = ALIGN(4);
        _sbss = .;
        *(.bss .bss.*)
        *(COMMON)
        . = ALIGN(4);
        _ebss = .;
    } > RAM

    /* newlib's _sbrk grows the heap from `end` up to the stack */
    . = ALIGN(8);
    PROVIDE(end = .);
    PROVIDE(__end__ = .);

    _estack = ORIGIN(RAM) + LENGTH(RAM);
    _sstack = _estack - STACK_SIZE;
    ASSERT(_sstack >= end, "RAM overflow: data, bss and stack do not fit")
}
