/* QEMU mps2-an500 (`info mtree`): SSRAM1 4 MiB at 0x0 (code, loaded by -kernel: our
   "flash"), SSRAM2/3 4 MiB at 0x20000000 (data). A real STM32H743 has 2 MiB of flash and
   1 MiB of RAM (512 KiB AXI SRAM); the image's figures are reported against those. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   : ORIGIN = 0x20000000, LENGTH = 4M
}
