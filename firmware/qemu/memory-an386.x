/* QEMU mps2-an386 (Cortex-M4F) and mps2-an500 (Cortex-M7), one map: 4 MB SSRAM1 at 0 holds
   the code, 4 MB SSRAM2/3 at 0x20000000 the data. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   : ORIGIN = 0x20000000, LENGTH = 4M
}
