//! Where a process's lockstep batches spend their wall time: rendering, the control
//! periods, and within them the controllers' steps — totals that `dpl bench rollout`
//! resets before a run and reads after it.

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

/// Wall time a process's lockstep batches spent in their phases, summed over every batch
/// since the last [`reset_phase_times`] (for `dpl bench rollout`).
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct PhaseTimes {
    /// Rendering the cameras as tiles (s).
    pub render: f64,
    /// The control periods: the controllers' steps, then each episode acting and stepping
    /// its physics to the next control instant (s).
    pub control: f64,
    /// Of the control periods, the controllers' steps (s); the rest is physics (and
    /// applying the commands, recording).
    pub controllers: f64,
}

/// A phase's running total in nanoseconds.
pub(super) struct Phase(AtomicU64);

/// Adds the time until it is dropped to its phase.
pub(super) struct Timed<'p>(&'p Phase, Instant);

impl Phase {
    pub(super) fn time(&self) -> Timed<'_> {
        Timed(self, Instant::now())
    }

    fn seconds(&self) -> f64 {
        self.0.load(Ordering::Relaxed) as f64 * 1e-9
    }
}

impl Drop for Timed<'_> {
    fn drop(&mut self) {
        let ns = u64::try_from(self.1.elapsed().as_nanos()).unwrap_or(u64::MAX);
        self.0.0.fetch_add(ns, Ordering::Relaxed);
    }
}

pub(super) struct Phases {
    pub(super) render: Phase,
    pub(super) control: Phase,
    pub(super) controllers: Phase,
}

pub(super) static PHASES: Phases = Phases {
    render: Phase(AtomicU64::new(0)),
    control: Phase(AtomicU64::new(0)),
    controllers: Phase(AtomicU64::new(0)),
};

/// The phases' totals since the last [`reset_phase_times`].
pub fn phase_times() -> PhaseTimes {
    PhaseTimes {
        render: PHASES.render.seconds(),
        control: PHASES.control.seconds(),
        controllers: PHASES.controllers.seconds(),
    }
}

/// Sets the phases' totals to zero.
pub fn reset_phase_times() {
    for p in [&PHASES.render, &PHASES.control, &PHASES.controllers] {
        p.0.store(0, Ordering::Relaxed);
    }
}
