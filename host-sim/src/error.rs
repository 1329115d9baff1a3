//! The simulator's error: what failed to start or to serve, with its cause kept typed.

use std::fmt;
use std::io;

use biped_firmware::RobotError;
use biped_model::ModelError;

/// Why the simulator could not start or go on (a run's own errors are
/// [`RunError`](crate::run::RunError)).
#[derive(Debug)]
pub enum SimError {
    /// The world's configuration gives no plant: the model refused its parameters or
    /// its initial stance.
    World(ModelError),
    /// The firmware refused its configuration or the model parameters.
    Firmware(RobotError),
    /// `--socketcan` was asked of a build without the `socketcan` feature.
    SocketcanUnsupported,
    /// The SocketCAN interface could not be opened.
    Bridge {
        /// The interface's name (`vcan0`, `can0`).
        interface: String,
        /// Why.
        source: io::Error,
    },
    /// An I/O error of the server (binding its socket, writing to stdout).
    Io(io::Error),
}

impl fmt::Display for SimError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SimError::World(e) => write!(f, "the world's plant: {e}"),
            SimError::Firmware(e) => write!(f, "firmware: {e}"),
            SimError::SocketcanUnsupported => write!(
                f,
                "built without the `socketcan` feature: rebuild with --features socketcan"
            ),
            SimError::Bridge { interface, source } => write!(f, "{interface}: {source}"),
            SimError::Io(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for SimError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            SimError::Bridge { source, .. } => Some(source),
            SimError::Io(e) => Some(e),
            SimError::World(_) | SimError::Firmware(_) | SimError::SocketcanUnsupported => None,
        }
    }
}

impl From<io::Error> for SimError {
    fn from(e: io::Error) -> Self {
        SimError::Io(e)
    }
}

impl From<ModelError> for SimError {
    fn from(e: ModelError) -> Self {
        SimError::World(e)
    }
}

impl From<RobotError> for SimError {
    fn from(e: RobotError) -> Self {
        SimError::Firmware(e)
    }
}
