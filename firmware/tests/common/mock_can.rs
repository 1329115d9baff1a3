//! A scripted CAN bus and a settable clock for the tests that drive the Robot over the
//! CAN HAL. Included with `#[path]` (not a test target of its own).

use std::collections::VecDeque;

use biped_firmware::protocol::CanFrame;
use biped_firmware::Clock;

#[derive(Debug)]
pub struct BusError;
impl embedded_can::Error for BusError {
    fn kind(&self) -> embedded_can::ErrorKind {
        embedded_can::ErrorKind::Other
    }
}

#[derive(Default)]
pub struct MockBus {
    /// Frames to be received, oldest first.
    pub rx: VecDeque<CanFrame>,
    /// Every frame transmitted.
    pub tx: Vec<CanFrame>,
}

impl embedded_can::nb::Can for MockBus {
    type Frame = CanFrame;
    type Error = BusError;
    fn transmit(&mut self, frame: &CanFrame) -> nb::Result<Option<CanFrame>, BusError> {
        self.tx.push(*frame);
        Ok(None)
    }
    fn receive(&mut self) -> nb::Result<CanFrame, BusError> {
        self.rx.pop_front().ok_or(nb::Error::WouldBlock)
    }
}

pub struct FakeClock(pub std::rc::Rc<std::cell::Cell<u64>>);
impl Clock for FakeClock {
    fn now_us(&mut self) -> u64 {
        self.0.get()
    }
}
