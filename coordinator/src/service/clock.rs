//! The engine's clock, injected: every instant the engine reads and every
//! wait it makes goes through a [`Clock`]. The service runs on the
//! [`SystemClock`] (the monotonic clock and tokio's timers); tests run on a
//! [`ManualClock`], which moves only when the test moves it, so no test
//! waits out a real flush delay or a lease, and none is surprised by a
//! timer that fired while SQLite worked on another thread (as tokio's
//! paused clock does: it jumps whenever the runtime looks idle).

use std::fmt;
use std::future::Future;
use std::pin::Pin;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// A wait, boxed: the engine holds clocks as `Arc<dyn Clock>`.
pub type Sleep = Pin<Box<dyn Future<Output = ()> + Send + 'static>>;

/// What the engine reads the time from and waits on.
pub trait Clock: Send + Sync + fmt::Debug + 'static {
    /// The monotonic now.
    fn now(&self) -> Instant;

    /// Resolves once [`Clock::now`] has reached `deadline`.
    fn sleep_until(&self, deadline: Instant) -> Sleep;

    /// Resolves once `d` has passed.
    fn sleep(&self, d: Duration) -> Sleep {
        self.sleep_until(self.now() + d)
    }
}

/// `work` if it finishes before `deadline` on `clock`, else `None`.
pub async fn timeout_at<F: Future>(
    clock: &dyn Clock,
    deadline: Instant,
    work: F,
) -> Option<F::Output> {
    tokio::select! {
        out = work => Some(out),
        () = clock.sleep_until(deadline) => None,
    }
}

/// The machine's monotonic clock, with tokio's timers.
#[derive(Debug, Clone, Copy, Default)]
pub struct SystemClock;

impl Clock for SystemClock {
    fn now(&self) -> Instant {
        Instant::now()
    }

    fn sleep_until(&self, deadline: Instant) -> Sleep {
        Box::pin(tokio::time::sleep_until(deadline.into()))
    }
}

/// A clock that stands still until told to move ([`ManualClock::advance`],
/// [`ManualClock::advance_to_next`]); it knows who is waiting on it, and
/// for when.
#[derive(Debug, Clone)]
pub struct ManualClock {
    inner: Arc<Inner>,
}

#[derive(Debug)]
struct Inner {
    now: tokio::sync::watch::Sender<Instant>,
    /// The deadlines of the sleeps not yet over, by ticket.
    sleeping: Mutex<Vec<(u64, Instant)>>,
    next_ticket: std::sync::atomic::AtomicU64,
    /// Woken when a sleep starts.
    started: tokio::sync::Notify,
}

impl Default for ManualClock {
    fn default() -> ManualClock {
        ManualClock::new()
    }
}

impl ManualClock {
    /// A clock standing at the machine's now.
    pub fn new() -> ManualClock {
        ManualClock {
            inner: Arc::new(Inner {
                now: tokio::sync::watch::channel(Instant::now()).0,
                sleeping: Mutex::new(Vec::new()),
                next_ticket: std::sync::atomic::AtomicU64::new(0),
                started: tokio::sync::Notify::new(),
            }),
        }
    }

    /// Moves the clock on by `d`, waking the sleeps it ends.
    pub fn advance(&self, d: Duration) {
        self.inner.now.send_modify(|now| *now += d);
    }

    /// The deadlines of the sleeps going on, earliest first.
    pub fn sleeping(&self) -> Vec<Instant> {
        let mut at: Vec<Instant> = self.sleeping_now().iter().map(|&(_, t)| t).collect();
        at.sort_unstable();
        at
    }

    fn sleeping_now(&self) -> std::sync::MutexGuard<'_, Vec<(u64, Instant)>> {
        self.inner.sleeping.lock().expect(
            "a lock is never held across a panic: a panic stops the process (shell::stop_on_panic)",
        )
    }

    /// Waits until something sleeps on this clock for a time still to
    /// come; returns the deadlines of those sleeps, earliest first. (A sleep
    /// due already is being woken: it is not waited for.)
    pub async fn until_sleeping(&self) -> Vec<Instant> {
        self.until_sleeping_within(None).await
    }

    /// Like [`ManualClock::until_sleeping`], for sleeps that end within
    /// `within` of now (all of them: `None`).
    async fn until_sleeping_within(&self, within: Option<Duration>) -> Vec<Instant> {
        loop {
            let started = self.inner.started.notified();
            tokio::pin!(started);
            // Registered before looking, so a sleep that starts between the
            // look and the wait is not missed.
            started.as_mut().enable();
            let now = self.now();
            let horizon = within.and_then(|d| now.checked_add(d));
            let ahead: Vec<Instant> = self
                .sleeping()
                .into_iter()
                .filter(|&t| t > now && horizon.is_none_or(|h| t <= h))
                .collect();
            if !ahead.is_empty() {
                return ahead;
            }
            started.await;
        }
    }

    /// Waits until something sleeps on this clock for a time still to
    /// come, then moves the clock to the earliest such deadline (waking that
    /// sleep and any due with it). Returns how far the clock moved.
    pub async fn advance_to_next(&self) -> Duration {
        self.advance_to_next_within(None).await
    }

    /// Like [`ManualClock::advance_to_next`], for a sleep that ends within
    /// `within` of now (any: `None`): a test that means to let a short wait
    /// pass (a flush) does not move the clock past a long one (a lease).
    pub async fn advance_to_next_within(&self, within: Option<Duration>) -> Duration {
        let next = self.until_sleeping_within(within).await[0];
        let now = self.now();
        self.inner.now.send_modify(|now| *now = (*now).max(next));
        next.saturating_duration_since(now)
    }
}

impl Clock for ManualClock {
    fn now(&self) -> Instant {
        *self.inner.now.borrow()
    }

    /// The sleep counts as going on from this call (not from its first
    /// poll), so a test that looks for it finds it once it is made.
    fn sleep_until(&self, deadline: Instant) -> Sleep {
        /// Ends the sleep's entry however it ends (done or dropped).
        struct Entry(Arc<Inner>, u64);
        impl Drop for Entry {
            fn drop(&mut self) {
                let mut sleeping = self.0.sleeping.lock().expect("a lock is never held across a panic: a panic stops the process (shell::stop_on_panic)");
                sleeping.retain(|&(ticket, _)| ticket != self.1);
            }
        }
        let inner = self.inner.clone();
        let mut now = inner.now.subscribe();
        if *now.borrow() >= deadline {
            return Box::pin(std::future::ready(()));
        }
        let ticket = inner
            .next_ticket
            .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        inner
            .sleeping
            .lock()
            .expect("a lock is never held across a panic: a panic stops the process (shell::stop_on_panic)")
            .push((ticket, deadline));
        let entry = Entry(inner.clone(), ticket);
        inner.started.notify_waiters();
        Box::pin(async move {
            let _entry = entry;
            // The sender lives as long as `inner`, which the entry holds.
            let _ = now.wait_for(|now| *now >= deadline).await;
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn a_manual_clock_moves_only_when_told_and_wakes_who_is_due() {
        let clock = ManualClock::new();
        let start = clock.now();
        let soon = tokio::spawn(clock.sleep(Duration::from_millis(250)));
        let later = tokio::spawn(clock.sleep(Duration::from_secs(30)));
        // Nothing moves by itself.
        tokio::task::yield_now().await;
        assert_eq!(clock.now(), start);
        assert_eq!(clock.advance_to_next().await, Duration::from_millis(250));
        soon.await.unwrap();
        assert!(!later.is_finished());
        assert_eq!(clock.sleeping(), vec![start + Duration::from_secs(30)]);
        clock.advance(Duration::from_secs(60));
        later.await.unwrap();
        assert!(clock.sleeping().is_empty());
        assert_eq!(
            clock.now(),
            start + Duration::from_millis(250) + Duration::from_secs(60)
        );
        // A sleep already due does not wait; one goes on from when it is
        // made, and a dropped one leaves no entry.
        clock.sleep_until(start).await;
        let made = clock.sleep(Duration::from_secs(1));
        assert_eq!(clock.sleeping(), vec![clock.now() + Duration::from_secs(1)]);
        drop(made);
        assert!(clock.sleeping().is_empty());
        assert_eq!(
            timeout_at(&clock, clock.now(), std::future::pending::<()>()).await,
            None
        );
    }
}
