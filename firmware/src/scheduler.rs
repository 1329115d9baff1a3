//! A fixed-period scheduler: decides when a tick is due, measures each tick with the clock
//! and counts overruns, missed periods and clock faults. Pure bookkeeping on timestamps, so
//! a fake clock makes it deterministic.
//!
//! Deadlines stay on the grid `first + k * period`: a late tick does not shift later ones,
//! and the periods skipped over are counted as missed (their ticks are dropped, not run
//! back to back, which would only make the backlog worse).

/// Counters and the latest timing figures. All counters saturate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct SchedulerStats {
    /// Ticks started.
    pub ticks: u32,
    /// Ticks whose duration exceeded the period.
    pub overruns: u32,
    /// Overruns in a row up to the latest tick (0 after a tick that fitted).
    pub consecutive_overruns: u32,
    /// Periods that passed without a tick (the tick came too late for them).
    pub missed_periods: u32,
    /// Times the clock went backward (between ticks or inside one).
    pub clock_backward: u32,
    /// Tick starts that read the same time as the previous tick's start: the clock did
    /// not advance over a whole tick.
    pub clock_stalls: u32,
    /// Such stalled tick starts in a row up to the latest tick (0 after one that advanced).
    pub consecutive_stalls: u32,
    /// Duration of the latest tick (µs, saturated).
    pub last_duration_us: u32,
    /// Longest tick so far (µs).
    pub max_duration_us: u32,
}

/// What the clock did between the previous tick and this one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum ClockEvent {
    /// On time, or late within one period.
    Normal,
    /// Whole periods were skipped (a late tick or a forward clock jump).
    Missed(u32),
    /// The clock went backward, since the previous tick or inside it (its end read
    /// earlier than its start): the grid was restarted at the new time.
    Backward,
}

/// A tick that is due now.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct TickStart {
    /// When the tick started (µs).
    pub start_us: u64,
    /// Time since the previous tick's start (µs), for integrators; one period on the first
    /// tick and after a backward jump, saturated to `u32::MAX`.
    pub dt_us: u32,
    /// What the clock did.
    pub event: ClockEvent,
}

/// The fixed-period scheduler.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Scheduler {
    period_us: u64,
    /// The next deadline on the grid, or `None` before the first tick.
    next_due_us: Option<u64>,
    /// Start of the previous tick.
    last_start_us: u64,
    /// Latest time seen from the clock, to detect backward steps.
    last_seen_us: u64,
    /// The previous tick ended before it started: the next tick reports
    /// [`ClockEvent::Backward`] although its own start looks normal.
    backward_in_tick: bool,
    stats: SchedulerStats,
}

/// `span / period` (0 for a zero period). A tick on time is less than a period late: the
/// common case needs no 64-bit division, which the M4 does in software (`__aeabi_uldivmod`,
/// about a hundred instructions each, twice a tick).
#[inline]
fn whole_periods(span: u64, period: u64) -> u64 {
    if span < period {
        0
    } else {
        span.checked_div(period).unwrap_or(0)
    }
}

impl Scheduler {
    /// A scheduler with the given period (µs); a period of 0 is taken as 1 µs.
    pub const fn new(period_us: u32) -> Self {
        let period_us = if period_us == 0 { 1 } else { period_us as u64 };
        Scheduler {
            period_us,
            next_due_us: None,
            last_start_us: 0,
            last_seen_us: 0,
            backward_in_tick: false,
            stats: SchedulerStats {
                ticks: 0,
                overruns: 0,
                consecutive_overruns: 0,
                missed_periods: 0,
                clock_backward: 0,
                clock_stalls: 0,
                consecutive_stalls: 0,
                last_duration_us: 0,
                max_duration_us: 0,
            },
        }
    }

    /// The period (µs).
    pub const fn period_us(&self) -> u64 {
        self.period_us
    }

    /// The counters.
    pub const fn stats(&self) -> &SchedulerStats {
        &self.stats
    }

    /// Microseconds until the next tick is due at `now_us` (0 if due).
    pub fn wait_us(&self, now_us: u64) -> u64 {
        match self.next_due_us {
            Some(due) if now_us >= self.last_seen_us => due.saturating_sub(now_us),
            _ => 0,
        }
    }

    /// If a tick is due at `now_us`, starts it; else `None`. A clock that went backward
    /// (now, or inside the previous tick) always starts a tick, reported as
    /// [`ClockEvent::Backward`], so that a broken clock cannot stall the control loop and
    /// no backward step goes unreported.
    pub fn poll(&mut self, now_us: u64) -> Option<TickStart> {
        let period = self.period_us;
        let stepped_back = now_us < self.last_seen_us;
        if stepped_back {
            self.stats.clock_backward = self.stats.clock_backward.saturating_add(1);
        }
        // Already counted by `finish`; reported by the first tick that starts after it.
        let backward = stepped_back || self.backward_in_tick;
        self.last_seen_us = now_us;
        let (event, dt_us) = match self.next_due_us {
            None => (ClockEvent::Normal, period),
            Some(_) if backward => (ClockEvent::Backward, period),
            Some(due) if now_us < due => return None,
            Some(due) => {
                let missed = whole_periods(now_us.saturating_sub(due), period);
                let event = if missed == 0 {
                    ClockEvent::Normal
                } else {
                    let missed = u32::try_from(missed).unwrap_or(u32::MAX);
                    self.stats.missed_periods = self.stats.missed_periods.saturating_add(missed);
                    ClockEvent::Missed(missed)
                };
                (event, now_us.saturating_sub(self.last_start_us))
            }
        };
        // Next deadline: the first grid point after now (restart the grid on a backward
        // jump or the first tick).
        let next = match self.next_due_us {
            Some(due) if !backward && now_us >= due => {
                match whole_periods(now_us.saturating_sub(due), period) {
                    // On time: no saturating 64-bit multiply.
                    0 => due.saturating_add(period),
                    skipped => due.saturating_add(skipped.saturating_add(1).saturating_mul(period)),
                }
            }
            _ => now_us.saturating_add(period),
        };
        self.next_due_us = Some(next);
        self.backward_in_tick = false;
        self.note_start(now_us);
        Some(TickStart {
            start_us: now_us,
            dt_us: u32::try_from(dt_us).unwrap_or(u32::MAX),
            event,
        })
    }

    /// Starts a tick now whether or not it is due (a timer interrupt that already fires
    /// at the period): as [`Scheduler::poll`] when due; early, it keeps the grid and
    /// reports the time since the previous start.
    pub fn start(&mut self, now_us: u64) -> TickStart {
        if let Some(t) = self.poll(now_us) {
            return t;
        }
        let dt_us = now_us.saturating_sub(self.last_start_us);
        self.note_start(now_us);
        TickStart {
            start_us: now_us,
            dt_us: u32::try_from(dt_us).unwrap_or(u32::MAX),
            event: ClockEvent::Normal,
        }
    }

    /// Counts a tick that starts at `now_us` and tracks stalls: a start that reads the
    /// same time as the previous tick's start means the clock did not move for a period.
    fn note_start(&mut self, now_us: u64) {
        if self.stats.ticks > 0 && now_us == self.last_start_us {
            self.stats.clock_stalls = self.stats.clock_stalls.saturating_add(1);
            self.stats.consecutive_stalls = self.stats.consecutive_stalls.saturating_add(1);
        } else {
            self.stats.consecutive_stalls = 0;
        }
        self.last_start_us = now_us;
        self.stats.ticks = self.stats.ticks.saturating_add(1);
    }

    /// Records the end of the tick that started at `start_us`; returns its duration (µs).
    /// An end before the start (the clock went backward during the tick) counts as a
    /// backward step and a zero duration, and the next tick reports it as
    /// [`ClockEvent::Backward`]: the end reading looks like an ordinary time to the next
    /// start, so without this the step would be seen only by the counter.
    pub fn finish(&mut self, start_us: u64, end_us: u64) -> u32 {
        if end_us < start_us {
            self.stats.clock_backward = self.stats.clock_backward.saturating_add(1);
            self.backward_in_tick = true;
        }
        self.last_seen_us = end_us;
        let duration = u32::try_from(end_us.saturating_sub(start_us)).unwrap_or(u32::MAX);
        self.stats.last_duration_us = duration;
        self.stats.max_duration_us = self.stats.max_duration_us.max(duration);
        if u64::from(duration) > self.period_us {
            self.stats.overruns = self.stats.overruns.saturating_add(1);
            self.stats.consecutive_overruns = self.stats.consecutive_overruns.saturating_add(1);
        } else {
            self.stats.consecutive_overruns = 0;
        }
        duration
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn on_time_late_and_missed() {
        let mut s = Scheduler::new(1000);
        let t = s.poll(5).expect("first tick is due");
        assert_eq!(
            (t.start_us, t.dt_us, t.event),
            (5, 1000, ClockEvent::Normal)
        );
        assert_eq!(s.finish(5, 205), 200);
        assert!(s.poll(900).is_none());
        assert_eq!(s.wait_us(900), 105);
        let t = s.poll(1005).expect("due");
        assert_eq!((t.dt_us, t.event), (1000, ClockEvent::Normal));
        // 400 µs late: still the same period; the next deadline stays on the grid.
        let t = s.poll(2405).expect("due");
        assert_eq!(t.event, ClockEvent::Normal);
        assert!(s.poll(3004).is_none());
        // 3.5 periods late: three missed.
        let t = s.poll(6505).expect("due");
        assert_eq!(t.event, ClockEvent::Missed(3));
        assert_eq!(s.stats().missed_periods, 3);
        assert!(s.poll(7004).is_none());
        assert!(s.poll(7005).is_some());
    }

    #[test]
    fn overruns_and_backward_clock() {
        let mut s = Scheduler::new(1000);
        let t = s.poll(0).expect("due");
        s.finish(t.start_us, 1500);
        assert_eq!(s.stats().overruns, 1);
        assert_eq!(s.stats().consecutive_overruns, 1);
        let t = s.poll(1500).expect("due");
        s.finish(t.start_us, 1600);
        assert_eq!(s.stats().consecutive_overruns, 0);
        let t = s.poll(100).expect("a backward step starts a tick");
        assert_eq!(t.event, ClockEvent::Backward);
        assert_eq!(s.stats().clock_backward, 1);
        assert!(s.poll(1099).is_none());
        assert!(s.poll(1100).is_some());
        assert_eq!(s.finish(1100, 1000), 0);
        assert_eq!(s.stats().clock_backward, 2);
        let _ = Scheduler::new(0).poll(u64::MAX);
    }

    #[test]
    fn a_backward_step_inside_a_tick_is_reported_by_the_next_tick() {
        let mut s = Scheduler::new(1000);
        let t = s.start(10_200_000);
        assert_eq!(s.finish(t.start_us, 9_200_000), 0);
        assert_eq!(s.stats().clock_backward, 1);
        // The next start reads later than the end: only the flag tells.
        let t = s.start(9_201_000);
        assert_eq!(t.event, ClockEvent::Backward);
        assert_eq!(s.stats().clock_backward, 1, "counted once");
        s.finish(t.start_us, 9_201_100);
        assert_eq!(s.start(9_202_000).event, ClockEvent::Normal);
    }

    #[test]
    fn a_stopped_clock_counts_stalls_in_a_row() {
        let mut s = Scheduler::new(1000);
        for k in 0..4 {
            let t = s.start(5000);
            s.finish(t.start_us, 5000);
            assert_eq!(s.stats().consecutive_stalls, k);
        }
        assert_eq!(s.stats().clock_stalls, 3);
        let t = s.start(6000);
        s.finish(t.start_us, 6000);
        assert_eq!(s.stats().consecutive_stalls, 0);
        assert_eq!(s.stats().clock_stalls, 3);
    }
}
