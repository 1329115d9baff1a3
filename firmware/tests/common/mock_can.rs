//! A scripted CAN bus and a settable clock for the tests that drive the Robot over the
//! CAN HAL. Included with `#[path]` (not a test target of its own).

use std::collections::VecDeque;

use biped_firmware::protocol::{
    CanFrame, ImuFlags, ImuSample, Joint, JointFeedback, JointFlags, Message,
};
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

/// The joint angles every [`feed`] reports (rad; hips then knees, [`Joint::ALL`]'s
/// order): the crouched stand, so that the Robot's plausibility checks pass.
pub const POSE: [f32; 4] = [0.540, 0.283, 0.625, 0.748];

/// Queues one period of sensor frames, as the bus would deliver them: a level IMU
/// sample, then each servo's feedback at [`POSE`], at rest, all with sequence `seq`, the
/// servos reporting `disabled` (limp) or not.
pub fn feed(bus: &mut MockBus, seq: u8, disabled: bool) {
    let imu = ImuSample::new(0.0, 0.0, 9.81, seq, ImuFlags::default()).expect("finite");
    bus.rx.push_back(Message::ImuSample(imu).to_frame());
    for (j, a) in Joint::ALL.iter().zip(POSE) {
        let flags = JointFlags {
            disabled,
            ..JointFlags::default()
        };
        let fb = JointFeedback::new(a, 0.0, seq, flags).expect("finite");
        bus.rx.push_back(
            Message::JointFeedback {
                joint: *j,
                feedback: fb,
            }
            .to_frame(),
        );
    }
}
