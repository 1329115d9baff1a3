/* QEMU mps2-an505 (Cortex-M33), secure state, where the core starts (its secure VTOR resets
   to 0x10000000): ZBT SSRAM1 (4 MB) at its secure alias 0x10000000 holds the code, SSRAM2
   and SSRAM3 (2 MB each, contiguous) at their secure alias 0x38000000 the data. */
MEMORY
{
  FLASH : ORIGIN = 0x10000000, LENGTH = 4M
  RAM   : ORIGIN = 0x38000000, LENGTH = 4M
}
