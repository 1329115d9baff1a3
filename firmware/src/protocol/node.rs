//! Who is on the bus ([`Node`], [`Joint`]) and the state and fault codes they report
//! ([`NodeState`], [`FaultCode`]).

use super::ProtocolError;

/// Defines a fieldless `#[repr(u8)]` enum of wire codes from one list of variants
/// (documentation, code and, optionally, the name in the DBC), with what every wire enum
/// of the protocol has:
///
/// - `COUNT` and `ALL` (every variant, in list order);
/// - the code getter and the checked conversion from a code, under the names and with
///   the result type given (e.g. `fn from_code(code: u8) -> Result<Self, ProtocolError>
///   = Ok else Err(..)`: the variant is wrapped in `Ok`, any other code gives the
///   `else` expression);
/// - `index` / `from_index`, the dense position in `ALL`;
/// - with DBC names: `dbc_name`, `DBC_VALUES` (the `VAL_` table) and `dbc_comment` (the
///   variant's documentation as one line).
macro_rules! wire_enum {
    (
        $(#[$attr:meta])*
        pub enum $name:ident {
            $(#[doc = $code_doc:literal])+
            fn $code:ident(self) -> u8;
            $(#[doc = $from_doc:literal])+
            fn $from:ident($arg:ident: u8) -> $ret:ty = $wrap:ident else $fallback:expr;
            $(
                $(#[doc = $doc:literal])+
                $variant:ident = $value:literal, $dbc:literal;
            )+
        }
    ) => {
        wire_enum! {
            $(#[$attr])*
            pub enum $name {
                $(#[doc = $code_doc])+
                fn $code(self) -> u8;
                $(#[doc = $from_doc])+
                fn $from($arg: u8) -> $ret = $wrap else $fallback;
                $( $(#[doc = $doc])+ $variant = $value; )+
            }
        }

        impl $name {
            /// Name in the DBC (`BU_` list or `VAL_` table).
            pub const fn dbc_name(self) -> &'static str {
                match self {
                    $(Self::$variant => $dbc,)+
                }
            }

            /// The DBC's `VAL_` table: every code and its [`dbc_name`](Self::dbc_name).
            pub const DBC_VALUES: &'static [(i32, &'static str)] = &[$(($value, $dbc)),+];

            /// The variant's documentation as one line: its comment in the DBC.
            pub const fn dbc_comment(self) -> &'static str {
                match self {
                    $(Self::$variant => concat!($($doc),+).trim_ascii(),)+
                }
            }
        }
    };

    (
        $(#[$attr:meta])*
        pub enum $name:ident {
            $(#[doc = $code_doc:literal])+
            fn $code:ident(self) -> u8;
            $(#[doc = $from_doc:literal])+
            fn $from:ident($arg:ident: u8) -> $ret:ty = $wrap:ident else $fallback:expr;
            $(
                $(#[doc = $doc:literal])+
                $variant:ident = $value:literal;
            )+
        }
    ) => {
        $(#[$attr])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
        #[cfg_attr(feature = "defmt", derive(defmt::Format))]
        #[cfg_attr(feature = "serde", derive(serde::Serialize))]
        #[repr(u8)]
        pub enum $name {
            $( $(#[doc = $doc])+ $variant = $value, )+
        }

        impl $name {
            /// Number of variants.
            pub const COUNT: usize = Self::ALL.len();

            /// Every variant, in [`index`](Self::index) order.
            pub const ALL: [$name; [$($value),+].len()] = [$(Self::$variant),+];

            $(#[doc = $code_doc])+
            pub const fn $code(self) -> u8 {
                self as u8
            }

            $(#[doc = $from_doc])+
            pub const fn $from($arg: u8) -> $ret {
                match $arg {
                    $($value => $wrap(Self::$variant),)+
                    _ => $fallback,
                }
            }

            /// Dense index 0..[`COUNT`](Self::COUNT), the position in [`ALL`](Self::ALL),
            /// for per-variant tables.
            pub const fn index(self) -> usize {
                // The same variants without codes count 0, 1, 2, ...
                enum Dense {
                    $($variant),+
                }
                match self {
                    $(Self::$variant => Dense::$variant as usize,)+
                }
            }

            /// The variant at this index of [`ALL`](Self::ALL).
            pub const fn from_index(index: usize) -> Option<Self> {
                let mut rest: &[Self] = &Self::ALL;
                let mut skip = index;
                while let [first, tail @ ..] = rest {
                    if skip == 0 {
                        return Some(*first);
                    }
                    skip -= 1;
                    rest = tail;
                }
                None
            }
        }
    };
}

wire_enum! {
    /// A node on the bus, by its node id (the low byte of its `Status` and `Heartbeat` ids,
    /// CANopen style: node 0 is not used).
    ///
    /// Servos are nodes 1..=4, the same numbers as their [`Joint`]s; the IMU is node 5; nodes
    /// 6..=9 are kept free for more sensors (e.g. foot contacts) so that the servos and
    /// sensors stay contiguous; the main MCU is node 0x0A.
    pub enum Node {
        /// The node id, 1..=5 or 0x0A.
        fn id(self) -> u8;
        /// The node with this id.
        fn from_id(id: u8) -> Option<Node> = Some else None;

        /// Left hip servo (node 1, joint 1).
        HipLeftServo = 1, "SERVO_HIP_LEFT";
        /// Right hip servo (node 2, joint 2).
        HipRightServo = 2, "SERVO_HIP_RIGHT";
        /// Left knee servo (node 3, joint 3).
        KneeLeftServo = 3, "SERVO_KNEE_LEFT";
        /// Right knee servo (node 4, joint 4).
        KneeRightServo = 4, "SERVO_KNEE_RIGHT";
        /// Torso IMU (node 5).
        Imu = 5, "IMU";
        /// Main MCU (node 0x0A): estimator and controller.
        Mcu = 0x0A, "MCU";
    }
}

impl Node {
    /// The joint this node drives, if it is a servo (a servo's node id is its joint's
    /// number).
    pub const fn joint(self) -> Option<Joint> {
        Joint::from_number(self.id())
    }

    /// Identifier of this node's `Status` message, 0x300 + node id.
    pub const fn status_id(self) -> u16 {
        super::status::ID_BASE + self.id() as u16
    }

    /// Identifier of this node's `Heartbeat` message, 0x700 + node id.
    pub const fn heartbeat_id(self) -> u16 {
        super::heartbeat::ID_BASE + self.id() as u16
    }
}

wire_enum! {
    /// A driven joint, numbered 1..=4 on the bus (its servo's node id and the low digit of
    /// its `JointFeedback` id, 0x120 + number).
    ///
    /// Angles and torques follow the model's conventions (`biped_model` `Coords`, `JointTorques`):
    /// a hip angle is `beta`, the thigh relative to the torso's downward extension,
    /// counter-clockwise positive; a knee angle is `gamma`, the shank relative to the thigh,
    /// clockwise positive; a positive torque drives its joint's angle up.
    ///
    /// [`ALL`](Self::ALL) is `[hip_left, hip_right, knee_left, knee_right]`, the order of
    /// `JointTorques::to_array` in the model, and [`index`](Self::index) is `number - 1`.
    pub enum Joint {
        /// The joint number on the bus, 1..=4.
        fn number(self) -> u8;
        /// The joint with this number.
        fn from_number(number: u8) -> Option<Joint> = Some else None;

        /// Left hip, `betaL` (joint 1).
        HipLeft = 1;
        /// Right hip, `betaR` (joint 2).
        HipRight = 2;
        /// Left knee, `gammaL` (joint 3).
        KneeLeft = 3;
        /// Right knee, `gammaR` (joint 4).
        KneeRight = 4;
    }
}

impl Joint {
    /// Whether this is a hip (else a knee).
    pub const fn is_hip(self) -> bool {
        matches!(self, Joint::HipLeft | Joint::HipRight)
    }

    /// Identifier of this joint's `JointFeedback`, 0x120 + number (0x121..=0x124).
    pub const fn feedback_id(self) -> u16 {
        super::joint_feedback::ID_BASE + self.number() as u16
    }

    /// The joint whose `JointFeedback` has this identifier.
    pub const fn from_feedback_id(id: u16) -> Option<Joint> {
        if id > super::joint_feedback::ID_BASE && id <= super::joint_feedback::ID_BASE + 4 {
            Joint::from_number((id - super::joint_feedback::ID_BASE) as u8)
        } else {
            None
        }
    }

    /// The servo node that drives this joint (same number).
    pub const fn node(self) -> Node {
        match self {
            Joint::HipLeft => Node::HipLeftServo,
            Joint::HipRight => Node::HipRightServo,
            Joint::KneeLeft => Node::KneeLeftServo,
            Joint::KneeRight => Node::KneeRightServo,
        }
    }
}

wire_enum! {
    /// A node's operating state, in `Status` and `Heartbeat` byte 0.
    pub enum NodeState {
        /// The wire code.
        fn code(self) -> u8;
        /// The state with this wire code.
        fn from_code(code: u8) -> Result<NodeState, ProtocolError> =
            Ok else Err(ProtocolError::InvalidNodeState(code));

        /// Booting or self-testing; outputs off (a servo is limp).
        Init = 0, "Init";
        /// Working normally.
        Operational = 1, "Operational";
        /// Working with a non-fatal problem (the `fault` field says which), e.g. a servo
        /// limiting torque or the MCU running on a briefly stale sensor.
        Degraded = 2, "Degraded";
        /// Stopped by a fault (the `fault` field says which); outputs off until reset.
        Fault = 3, "Fault";
        /// Deliberately in the safe state: outputs off (servos limp), e.g. disabled by the
        /// MCU or after a fall. Left only by an explicit enable.
        Safe = 4, "Safe";
    }
}

wire_enum! {
    /// The most important active fault of a node, in `Status` byte 1.
    pub enum FaultCode {
        /// The wire code.
        fn code(self) -> u8;
        /// The fault with this wire code.
        fn from_code(code: u8) -> Result<FaultCode, ProtocolError> =
            Ok else Err(ProtocolError::InvalidFaultCode(code));

        /// No fault.
        None = 0, "None";
        /// Servo: motor current above its limit.
        OverCurrent = 1, "OverCurrent";
        /// Servo (or any node): temperature above its limit.
        OverTemperature = 2, "OverTemperature";
        /// Servo: joint encoder read failed or is implausible.
        EncoderError = 3, "EncoderError";
        /// Servo: no valid `TorqueCommand` within its timeout, so it went limp.
        CommandTimeout = 4, "CommandTimeout";
        /// MCU: a sensor's frames stopped arriving (too old to use).
        SensorStale = 5, "SensorStale";
        /// MCU: a sensor value outside its plausible range.
        SensorOutOfRange = 6, "SensorOutOfRange";
        /// IMU or MCU: a sensor reported a fault (IMU `GYRO_FAULT`/`ACCEL_FAULT`).
        SensorFault = 7, "SensorFault";
        /// MCU: a fall was detected; all servos disabled.
        Fall = 8, "Fall";
        /// MCU: the control loop missed its period.
        Overrun = 9, "Overrun";
        /// Any node: CAN bus errors (error-passive or bus-off seen).
        BusError = 10, "BusError";
    }
}
