/* QEMU mps2-an386 (Cortex-M4F, AN386): SSRAM1 is mapped at 0x00000000 (4 MB, "code"),
 * SSRAM2/3 at 0x20000000 (4 MB, "data"). We deliberately use much less: 512 KiB of
 * flash and 128 KiB of RAM, the size of an STM32G4-class converter MCU, so the link
 * fails if the controller ever outgrows one. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 512K
  RAM   : ORIGIN = 0x20000000, LENGTH = 128K
}
