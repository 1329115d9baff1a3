//! Driver for the Arm CMSDK APB UART (the UARTs of the MPS2 boards; QEMU's
//! `cmsdk-apb-uart`), polled, as a [`ByteStream`] for the firmware's SLCAN link.
//!
//! Registers (Arm CMSDK technical reference, DDI 0479): `DATA` (+0x00), `STATE` (+0x04:
//! bit 0 TX buffer full, bit 1 RX buffer full, bit 2 TX overrun, bit 3 RX overrun), `CTRL`
//! (+0x08: bit 0 TX enable, bit 1 RX enable), `INTSTATUS`/`INTCLEAR` (+0x0C), `BAUDDIV`
//! (+0x10, at least 16). The buffers hold one byte each way.

use biped_firmware::slcan::ByteStream;

/// UART0 of QEMU's `mps2-an386` (and AN385): the first `-serial` of the command line.
pub const MPS2_UART0: usize = 0x4000_4000;

const DATA: usize = 0x00;
const STATE: usize = 0x04;
const CTRL: usize = 0x08;
const INTCLEAR: usize = 0x0C;
const BAUDDIV: usize = 0x10;

const STATE_TX_FULL: u32 = 1 << 0;
const STATE_RX_FULL: u32 = 1 << 1;
const STATE_RX_OVERRUN: u32 = 1 << 3;
const CTRL_TX_EN: u32 = 1 << 0;
const CTRL_RX_EN: u32 = 1 << 1;
const CTRL_RX_INTEN: u32 = 1 << 3;
const INT_RX: u32 = 1 << 1;

/// A receive overrun: a byte arrived while the previous one was still unread and was lost.
/// (QEMU's model holds the sender back instead, so it never happens there; a real UART
/// at 1 Mbaud read late does.)
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RxOverrun;

/// One CMSDK APB UART, polled.
pub struct CmsdkUart {
    base: usize,
    overruns: u32,
}

impl CmsdkUart {
    /// The UART at `base`, enabled both ways with baud divider `bauddiv` (core clock /
    /// baud rate, at least 16; QEMU ignores the rate).
    ///
    /// # Safety
    /// `base` must be the address of a CMSDK APB UART that nothing else drives.
    pub unsafe fn new(base: usize, bauddiv: u32) -> Self {
        let uart = CmsdkUart { base, overruns: 0 };
        uart.write(BAUDDIV, bauddiv.max(16));
        uart.write(CTRL, CTRL_TX_EN | CTRL_RX_EN);
        uart
    }

    /// Raises the receive interrupt (`mps2-an386` UART0: IRQ 0) while a byte waits.
    pub fn enable_rx_interrupt(&mut self) {
        let ctrl = self.read(CTRL);
        self.write(CTRL, ctrl | CTRL_RX_INTEN);
    }

    /// Whether a received byte waits.
    pub fn rx_ready(&self) -> bool {
        self.read(STATE) & STATE_RX_FULL != 0
    }

    /// Clears the receive interrupt (it is raised again while a byte waits).
    pub fn clear_rx_interrupt(&mut self) {
        self.write(INTCLEAR, INT_RX);
    }

    /// Receive overruns seen so far.
    pub fn overruns(&self) -> u32 {
        self.overruns
    }

    fn read(&self, offset: usize) -> u32 {
        // SAFETY: a register of the UART `new` was given, word aligned.
        unsafe { core::ptr::read_volatile((self.base + offset) as *const u32) }
    }

    fn write(&self, offset: usize, value: u32) {
        // SAFETY: as in `read`.
        unsafe { core::ptr::write_volatile((self.base + offset) as *mut u32, value) }
    }
}

impl ByteStream for CmsdkUart {
    type Error = RxOverrun;

    fn read_byte(&mut self) -> nb::Result<u8, RxOverrun> {
        let state = self.read(STATE);
        if state & STATE_RX_OVERRUN != 0 {
            // Write-one-to-clear; the byte in the buffer is still good.
            self.write(STATE, STATE_RX_OVERRUN);
            self.overruns = self.overruns.wrapping_add(1);
            return Err(nb::Error::Other(RxOverrun));
        }
        if state & STATE_RX_FULL == 0 {
            return Err(nb::Error::WouldBlock);
        }
        Ok(self.read(DATA) as u8)
    }

    fn write_byte(&mut self, byte: u8) -> nb::Result<(), RxOverrun> {
        if self.read(STATE) & STATE_TX_FULL != 0 {
            return Err(nb::Error::WouldBlock);
        }
        self.write(DATA, u32::from(byte));
        Ok(())
    }
}
