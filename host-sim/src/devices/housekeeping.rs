//! Housekeeping of the mock devices: the `Status` and `Heartbeat` frames every node
//! sends besides its data.

use biped_firmware::protocol::{
    CanFrame, FaultCode, Heartbeat, Message, Node, NodeState, Status, HOUSEKEEPING_PERIOD_MS,
};

/// Housekeeping (`Status` and `Heartbeat`) schedule of a node: every
/// [`HOUSEKEEPING_PERIOD_MS`], at a phase of its own so that nodes do not all send in the
/// same millisecond.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Housekeeping {
    phase_ms: u64,
    status_seq: u8,
    heartbeat_counter: u8,
    last_state: Option<(NodeState, FaultCode)>,
}

/// Milliseconds between the housekeeping phases of consecutive node ids: prime to the
/// 100 ms housekeeping period, so that the nodes' `Status` and `Heartbeat` frames fall in
/// different milliseconds (node 1 at 17 ms, node 2 at 34 ms, ...).
const HOUSEKEEPING_PHASE_STEP_MS: u64 = 17;

impl Housekeeping {
    pub(crate) fn new(node: Node) -> Self {
        Housekeeping {
            phase_ms: (u64::from(node.id()) * HOUSEKEEPING_PHASE_STEP_MS)
                % u64::from(HOUSEKEEPING_PERIOD_MS),
            status_seq: 0,
            heartbeat_counter: 0,
            last_state: None,
        }
    }

    /// Appends this period's `Status` (periodic or on a change) and `Heartbeat` frames.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn emit(
        &mut self,
        node: Node,
        tick: u64,
        state: NodeState,
        fault: FaultCode,
        error_count: u64,
        detail: u64,
        out: &mut Vec<CanFrame>,
    ) {
        let due = tick % u64::from(HOUSEKEEPING_PERIOD_MS) == self.phase_ms;
        let changed = self.last_state != Some((state, fault));
        if due || changed {
            self.last_state = Some((state, fault));
            let status = Status {
                state,
                fault,
                error_count: error_count.min(u64::from(u16::MAX)) as u16,
                detail: detail.min(u64::from(u16::MAX)) as u16,
                temperature_c: Some(35),
                seq: self.status_seq,
            };
            self.status_seq = self.status_seq.wrapping_add(1);
            out.push(Message::Status { node, status }.to_frame());
        }
        if due {
            let heartbeat = Heartbeat {
                state,
                counter: self.heartbeat_counter,
            };
            self.heartbeat_counter = self.heartbeat_counter.wrapping_add(1);
            out.push(Message::Heartbeat { node, heartbeat }.to_frame());
        }
    }
}
