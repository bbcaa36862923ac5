//! The body's physics one frame ahead of SUMO, on a thread of its own.
//!
//! A frame's chain is SUMO's step, then b4c's reads and decisions, then
//! the body's step to where SUMO's ego goes next. The body's step (rapier,
//! four sub-steps) was the largest of b4c's stages, and it waited on SUMO
//! while the machine's second core idled. So the body runs a frame ahead:
//! the command for its step from `t + dt` to `t + 2 dt` is made at frame `t`
//! from its state at `t + dt` (already known) and the driver's decisions
//! and SUMO's advice at `t`, and the step runs while SUMO steps from `t` to
//! `t + dt`. The driver acts on what it saw one frame (40 ms) earlier.
//!
//! Both ways of running it, [`Stepper::Inline`] and [`Stepper::Thread`],
//! give the same states bit for bit: the thread only moves where
//! `EgoBody::step` runs, not what it is given.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::{Scope, ScopedJoinHandle};

use super::body::{Command, EgoBody, EgoState};

pub enum Stepper<'scope> {
    /// On the caller's thread (one core, or many runs in parallel).
    Inline { body: EgoBody, pending: Option<EgoState> },
    /// On a thread of `scope`: commands go in, states come back.
    Thread { shared: StopOnDrop, submitted: u64, worker: ScopedJoinHandle<'scope, ()> },
}

/// The hand-over between the run and the body's thread. The two poll
/// rather than block: a frame's step is 15 us against SUMO's 250 us, and a
/// blocking hand-over (a futex wake per frame, across virtual CPUs) cost
/// 8 us of the run's thread each frame, most of what moving the step saved.
pub struct Shared {
    command: Mutex<Option<Command>>,
    state: Mutex<Option<EgoState>>,
    /// Commands given, and steps done: the step is pending while they differ.
    given: AtomicU64,
    done: AtomicU64,
    stop: AtomicBool,
    /// Set if the body's thread panicked.
    failed: AtomicBool,
}

/// Poll `ready` until it holds or `give_up` does, spinning a little before
/// yielding the core.
fn wait_for(ready: impl Fn() -> bool, give_up: impl Fn() -> bool) -> bool {
    let mut spins = 0u32;
    loop {
        if ready() {
            return true;
        }
        if give_up() {
            return false;
        }
        if spins < 64 {
            spins += 1;
            std::hint::spin_loop();
        } else {
            std::thread::yield_now();
        }
    }
}

impl<'scope> Stepper<'scope> {
    pub fn inline(body: EgoBody) -> Stepper<'scope> {
        Stepper::Inline { body, pending: None }
    }

    pub fn spawn<'env>(scope: &'scope Scope<'scope, 'env>, mut body: EgoBody) -> Stepper<'scope> {
        let shared = Arc::new(Shared {
            command: Mutex::new(None),
            state: Mutex::new(None),
            given: AtomicU64::new(0),
            done: AtomicU64::new(0),
            stop: AtomicBool::new(false),
            failed: AtomicBool::new(false),
        });
        let theirs = Arc::clone(&shared);
        let worker = scope.spawn(move || {
            let s = theirs;
            // Marks the thread failed if a step panics, so the run's side
            // stops waiting.
            struct Failed<'a>(&'a AtomicBool, bool);
            impl Drop for Failed<'_> {
                fn drop(&mut self) {
                    if !self.1 {
                        self.0.store(true, Ordering::Release);
                    }
                }
            }
            let mut guard = Failed(&s.failed, false);
            let mut done = 0u64;
            while wait_for(|| s.given.load(Ordering::Acquire) > done, || s.stop.load(Ordering::Acquire)) {
                let cmd = s.command.lock().ok().and_then(|mut c| c.take());
                let Some(cmd) = cmd else { break };
                body.step(cmd);
                if let Ok(mut st) = s.state.lock() {
                    *st = Some(body.state());
                }
                done += 1;
                s.done.store(done, Ordering::Release);
            }
            guard.1 = true;
        });
        Stepper::Thread { shared: StopOnDrop(shared), submitted: 0, worker }
    }

    /// Start the body's next step under `cmd` (after the last one was
    /// collected).
    pub fn submit(&mut self, cmd: Command) -> Result<(), StepperStopped> {
        match self {
            Stepper::Inline { body, pending } => {
                body.step(cmd);
                *pending = Some(body.state());
                Ok(())
            }
            Stepper::Thread { shared, submitted, .. } => {
                if shared.failed.load(Ordering::Acquire) {
                    return Err(StepperStopped);
                }
                *shared.command.lock().map_err(|_| StepperStopped)? = Some(cmd);
                *submitted += 1;
                shared.given.store(*submitted, Ordering::Release);
                Ok(())
            }
        }
    }

    /// The state the last submitted step ended in.
    pub fn collect(&mut self) -> Result<EgoState, StepperStopped> {
        match self {
            Stepper::Inline { pending, .. } => pending.take().ok_or(StepperStopped),
            Stepper::Thread { shared, submitted, .. } => {
                let s: &Shared = shared;
                let target = *submitted;
                if !wait_for(|| s.done.load(Ordering::Acquire) >= target, || s.failed.load(Ordering::Acquire)) {
                    return Err(StepperStopped);
                }
                s.state.lock().map_err(|_| StepperStopped)?.take().ok_or(StepperStopped)
            }
        }
    }

    /// Stop the thread, if any, and wait for it.
    pub fn finish(self) -> Result<(), StepperStopped> {
        match self {
            Stepper::Inline { .. } => Ok(()),
            Stepper::Thread { shared, worker, .. } => {
                drop(shared);
                worker.join().map_err(|_| StepperStopped)
            }
        }
    }
}

/// The run's hold on [`Shared`]: dropping it (the run ending, early on an
/// error too) stops the body's thread, so the scope's join cannot hang.
pub struct StopOnDrop(Arc<Shared>);

impl std::ops::Deref for StopOnDrop {
    type Target = Shared;
    fn deref(&self) -> &Shared {
        &self.0
    }
}

impl Drop for StopOnDrop {
    fn drop(&mut self) {
        self.0.stop.store(true, Ordering::Release);
    }
}

/// The body's thread ended early (it panicked), or a state was collected
/// that no step was submitted for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StepperStopped;

impl std::fmt::Display for StepperStopped {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("the ego body's physics stopped")
    }
}

impl std::error::Error for StepperStopped {}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ego::body::CarParams;

    fn drive(mut s: Stepper<'_>) -> Vec<EgoState> {
        let mut out = Vec::new();
        for k in 0..200 {
            let cmd = Command { steer_rad: 0.05 * ((k as f64) * 0.05).sin(), accel: if k < 100 { 1.5 } else { -2.0 } };
            s.submit(cmd).expect("submit");
            out.push(s.collect().expect("collect"));
        }
        s.finish().expect("finish");
        out
    }

    #[test]
    fn the_thread_gives_the_inline_states_bit_for_bit() {
        let body = || EgoBody::new(CarParams::default(), [10.0, -4.8], 0.3, 12.0);
        let inline = drive(Stepper::inline(body()));
        let threaded = std::thread::scope(|scope| drive(Stepper::spawn(scope, body())));
        assert_eq!(inline, threaded);
        // The commands took effect: up to about 18 m/s, then down again.
        assert!(inline[99].speed_ms > 16.0 && inline[199].speed_ms < inline[99].speed_ms, "{:?} {:?}", inline[99], inline[199]);
    }

    #[test]
    fn a_run_that_stops_early_stops_the_thread() {
        // Dropped with a step pending and never finished: the scope's join
        // must still return.
        std::thread::scope(|scope| {
            let mut s = Stepper::spawn(scope, EgoBody::new(CarParams::default(), [0.0, 0.0], 0.0, 5.0));
            s.submit(Command::default()).expect("submit");
        });
    }

    #[test]
    fn collecting_without_a_step_is_an_error() {
        let mut s = Stepper::inline(EgoBody::new(CarParams::default(), [0.0, 0.0], 0.0, 5.0));
        assert_eq!(s.collect(), Err(StepperStopped));
    }
}
