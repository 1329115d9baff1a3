//! Host simulator for the biped: the plant (biped-model on compliant ground), mock CAN
//! servos and IMU speaking the firmware's protocol, an in-process CAN bus with load
//! accounting and fault injection, a socketcand-compatible TCP server, and closed-loop
//! runs of the firmware through its CAN HAL.

#![warn(missing_docs)]

pub mod bits;
pub mod bus;
pub mod controller;
pub mod devices;
pub mod error;
pub mod firmware;
pub mod gait;
pub mod host;
pub mod noise;
pub mod output;
pub mod plant;
pub mod plot;
pub mod run;
pub mod scenario;
pub mod serve;
pub mod slcan;
#[cfg(feature = "socketcan")]
pub mod socketcan_bridge;
pub mod socketcand;
pub mod sweep;
pub mod time;
pub mod trace;
pub mod world;

// The Python binding's `Sim` keeps a `World` and a `FirmwareController` behind a `Mutex`
// and runs them on whichever thread calls it, so both must stay `Send` (an `Rc` in the
// bus once broke that); `python/` is its own workspace, so this is where it shows.
const _: () = {
    const fn assert_send<T: Send>() {}
    assert_send::<world::World>();
    assert_send::<firmware::FirmwareController>();
};
