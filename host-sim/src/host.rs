//! A host tool on the simulated bus: sends `MotionCommand` (0x200) at its period, as a
//! python-can script on a laptop would, following a timed plan (stand, then walk at a
//! speed profile). It reaches the firmware only through the bus, like any other node.

use biped_firmware::protocol::motion_command::MotionMode;
use biped_firmware::protocol::{CanFrame, Message, MotionCommand};
use serde::Serialize;

use crate::time::NS_PER_MS;

/// The period of a host tool's `MotionCommand`s (ns): the protocol's 20 ms.
pub const MOTION_PERIOD_NS: u64 = 20 * NS_PER_MS;

/// One entry of a plan: from `from_ns` on, ask for `mode` at `speed_mps`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PlanStep {
    /// When the entry takes effect (ns).
    pub from_ns: u64,
    /// Mode code on the wire (0 idle, 1 stand, 2 walk).
    pub mode: u8,
    /// Walking speed (m/s; 0 outside walk).
    pub speed_mps: f32,
}

impl PlanStep {
    /// The mode asked for.
    pub fn motion_mode(&self) -> MotionMode {
        MotionMode::from_code(self.mode).unwrap_or(MotionMode::Stand)
    }
}

/// What the host tool asks for over time, sorted by time.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct MotionPlan {
    /// The entries, in time order.
    pub steps: Vec<PlanStep>,
}

impl MotionPlan {
    /// Stand until `walk_ns`, then walk at each `(from_ns, speed)` of `speeds` in turn.
    pub fn stand_then_walk(walk_ns: u64, speeds: &[(u64, f32)]) -> Self {
        let mut steps = vec![PlanStep {
            from_ns: 0,
            mode: MotionMode::Stand.code(),
            speed_mps: 0.0,
        }];
        for &(t, v) in speeds {
            steps.push(PlanStep {
                from_ns: t.max(walk_ns),
                mode: MotionMode::Walk.code(),
                speed_mps: v,
            });
        }
        steps.sort_by_key(|s| s.from_ns);
        MotionPlan { steps }
    }

    /// The entry in force at `t_ns`, if any.
    pub fn at(&self, t_ns: u64) -> Option<&PlanStep> {
        self.steps.iter().rev().find(|s| s.from_ns <= t_ns)
    }

    /// The commanded walking speed at `t_ns` (m/s), if walking is asked for then.
    pub fn walk_speed_at(&self, t_ns: u64) -> Option<f32> {
        self.at(t_ns)
            .filter(|s| s.motion_mode() == MotionMode::Walk)
            .map(|s| s.speed_mps)
    }

    /// When walking is first asked for (ns).
    pub fn walk_start_ns(&self) -> Option<u64> {
        self.steps
            .iter()
            .find(|s| s.motion_mode() == MotionMode::Walk)
            .map(|s| s.from_ns)
    }
}

/// The host tool's node: its plan, its sequence counter and what it sent.
#[derive(Debug, Clone)]
pub struct HostNode {
    plan: MotionPlan,
    seq: u8,
    sent: u64,
}

impl HostNode {
    /// A host tool following `plan`.
    pub fn new(plan: MotionPlan) -> Self {
        HostNode {
            plan,
            seq: 0,
            sent: 0,
        }
    }

    /// The plan.
    pub fn plan(&self) -> &MotionPlan {
        &self.plan
    }

    /// Commands sent so far.
    pub fn sent(&self) -> u64 {
        self.sent
    }

    /// The frame to send in the period starting at `t_ns` (`period_ns` long), if one is
    /// due: one every [`MOTION_PERIOD_NS`], from time 0.
    pub fn poll(&mut self, t_ns: u64, period_ns: u64) -> Option<CanFrame> {
        let phase = t_ns % MOTION_PERIOD_NS;
        // Due when a multiple of the period falls in [t, t + period).
        if phase != 0 && MOTION_PERIOD_NS - phase >= period_ns.max(1) {
            return None;
        }
        let step = *self.plan.at(t_ns)?;
        let cmd = MotionCommand::new(step.motion_mode(), step.speed_mps, self.seq).ok()?;
        self.seq = self.seq.wrapping_add(1);
        self.sent += 1;
        Some(Message::MotionCommand(cmd).to_frame())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_host_sends_every_20_ms_with_the_plan_in_force() {
        let plan =
            MotionPlan::stand_then_walk(100 * NS_PER_MS, &[(0, 0.8), (200 * NS_PER_MS, 1.2)]);
        let mut h = HostNode::new(plan);
        let mut frames = Vec::new();
        for k in 0..300u64 {
            if let Some(f) = h.poll(k * NS_PER_MS, NS_PER_MS) {
                frames.push((k, f));
            }
        }
        assert_eq!(frames.len(), 15);
        assert!(frames.iter().all(|(k, _)| k % 20 == 0));
        let decoded: Vec<_> = frames
            .iter()
            .map(|(k, f)| match Message::parse(f) {
                Ok(Message::MotionCommand(c)) => (*k, c.mode(), c.speed_mps(), c.seq()),
                other => panic!("{other:?}"),
            })
            .collect();
        assert_eq!(decoded[0].1, MotionMode::Stand);
        assert_eq!(decoded[4].1, MotionMode::Stand);
        assert_eq!(decoded[5].1, MotionMode::Walk);
        assert!((decoded[5].2 - 0.8).abs() < 0.006);
        assert!((decoded[10].2 - 1.2).abs() < 0.006);
        assert_eq!(decoded[14].3, 14);
        assert_eq!(h.sent(), 15);
    }
}
