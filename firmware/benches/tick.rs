//! One firmware tick on the host: sensors -> estimator -> controller -> actuators, in
//! Stand, against a HAL with fixed samples and a fake clock that advances one period per
//! tick. `cargo bench -p biped-firmware --bench tick`.

use std::hint::black_box;

use biped_firmware::{
    ActuatorError, Actuators, Clock, Config, ImuReading, Joint, JointCommand, JointReading, Mode,
    Robot, SensorError, Sensors,
};
use biped_model::{Params, Vec2};
use criterion::{criterion_group, criterion_main, Criterion};

#[path = "../tests/common/pose.rs"]
mod pose;

struct Fixed {
    now: u64,
    reads: u32,
    imu: ImuReading,
    joints: [JointReading; 4],
    last: JointCommand,
}

impl Clock for Fixed {
    fn now_us(&mut self) -> u64 {
        // One period per tick (two reads: start and end).
        self.reads = self.reads.wrapping_add(1);
        if self.reads % 2 == 1 {
            self.now += 1000;
        }
        self.now
    }
}

impl Sensors for Fixed {
    fn poll(&mut self, now_us: u64) {
        self.imu.timestamp_us = now_us;
        // A little motion so that the filters do real work.
        self.imu.gyro_z = 0.001 * ((now_us / 1000) % 7) as f32;
        for j in &mut self.joints {
            j.timestamp_us = now_us;
        }
    }
    fn imu(&mut self) -> Result<ImuReading, SensorError> {
        Ok(self.imu)
    }
    fn joint(&mut self, joint: Joint) -> Result<JointReading, SensorError> {
        self.joints
            .get(joint.index())
            .copied()
            .ok_or(SensorError::NoSample)
    }
}

impl Actuators for Fixed {
    fn command(&mut self, cmd: &JointCommand) -> Result<(), ActuatorError> {
        self.last = *cmd;
        Ok(())
    }
}

fn tick(c: &mut Criterion) {
    let mut hal = Fixed {
        now: 0,
        reads: 0,
        imu: ImuReading {
            accel: Vec2::new(0.0, 9.81),
            ..ImuReading::default()
        },
        joints: pose::standing_joint_angles().map(|a| JointReading {
            angle: a,
            ..JointReading::default()
        }),
        last: JointCommand::DISABLED,
    };
    let mut robot: Robot<64> = Robot::new(Config::DEFAULT, Params::RABBIT).expect("valid");
    robot.request_stand();
    for _ in 0..10 {
        robot.tick(&mut hal);
    }
    assert_eq!(robot.mode(), Mode::Stand);
    c.bench_function("firmware tick (Stand)", |b| {
        b.iter(|| black_box(robot.tick(black_box(&mut hal))))
    });
    assert_eq!(robot.mode(), Mode::Stand, "{:?}", robot.fault());
    assert!(hal.last.enable);
}

criterion_group!(benches, tick);
criterion_main!(benches);
