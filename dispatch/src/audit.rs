//! The audit: how many of a trusted worker's results are checked, so that
//! a worker that turns bad after earning trust is caught before a run
//! ends (docs/RELIABILITY.md §3a, "The audit").
//!
//! The rule. Let a worker's word alone carry `m` results of a run (its
//! results that no other worker agreed with before they counted). Each of
//! them is checked, by another worker, with probability at least
//! `p = Audit::rate(m)`, each draw independent of the others and unknown
//! to the worker (a keyed hash of the database's verification seed, the
//! game and the worker: [`crate::referee::check_draw`]). A result checked
//! and found false quarantines the worker, and everything that rests on
//! its word alone is discarded and played again.
//!
//! What it promises, for a worker that flips a share `f` of its `m`
//! results (`Audit::share`), either way a share can be meant:
//! - each result flipped with probability `f`, independently: a flipped
//!   result is left unchecked when there is one and none of them is
//!   checked, with probability `Π(1 − f·pᵢ) − (1 − f)^m ≤ (1 − f·p)^m −
//!   (1 − f)^m` (the second term is the chance that it flipped none);
//! - `⌈f·m⌉` results of its choosing flipped: all go unchecked with
//!   probability at most `(1 − p)^⌈f·m⌉`.
//!
//! [`Audit::rate`] is the least `p` that holds both to `Audit::miss`, in
//! closed form. Results checked at a higher rate only lower the miss, so
//! the coordinator may check a result when it counts at a rate projected
//! from the worker's share of the run ([`RunRecord::projected`]) and top
//! up at the run's end with the rate of the count it reached: the rate
//! falls as the count grows, so a result checked at the projected rate of
//! an early count needs nothing more.

use ids::WorkerId;
use std::collections::HashMap;

/// The audit's promise: a worker that flips a share `share` of its results
/// in a run (beyond those another worker agreed with) is caught before the
/// run ends, but for a probability of at most `miss`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Audit {
    /// The share of its results a lying worker is assumed to flip (0: no
    /// audit; results are spot-checked at the flat rate alone).
    pub share: f64,
    /// The most probability with which such a worker is missed.
    pub miss: f64,
}

impl Default for Audit {
    fn default() -> Audit {
        Audit {
            share: 0.05,
            miss: 0.001,
        }
    }
}

impl Audit {
    /// No audit: trusted workers' results are spot-checked at the flat
    /// rate only (the rule of the releases up to aeb776d).
    pub const OFF: Audit = Audit {
        share: 0.0,
        miss: 1.0,
    };

    /// Whether it audits nothing.
    pub fn is_off(self) -> bool {
        !(self.share > 0.0 && self.miss < 1.0)
    }

    /// Why these values make no audit, if they do not: a share in (0, 1]
    /// (or 0, off) and a miss in (0, 1).
    pub fn problem(self) -> Option<String> {
        if !(0.0..=1.0).contains(&self.share) {
            return Some(format!(
                "the audited share must be within 0..=1 (0: no audit), found {}",
                self.share
            ));
        }
        if !(self.miss > 0.0 && self.miss < 1.0) {
            return Some(format!(
                "the audit's miss probability must be above 0 and below 1, found {}",
                self.miss
            ));
        }
        None
    }

    /// The least probability with which each of `m` results must be
    /// checked so that a worker flipping a share [`Audit::share`] of them
    /// is missed with probability at most [`Audit::miss`] (the module's
    /// documentation derives it). 0 for no results, or no audit.
    pub fn rate(self, m: u64) -> f64 {
        if m == 0 || self.is_off() {
            return 0.0;
        }
        let (f, delta, m) = (self.share, self.miss, m as f64);
        // Each result flipped with probability f: (1 − f·p)^m = δ + (1 − f)^m.
        let none_flipped = (m * (-f).ln_1p()).exp();
        let each = (1.0 - ((delta + none_flipped).ln() / m).exp()) / f;
        // ⌈f·m⌉ chosen results flipped: (1 − p)^⌈f·m⌉ = δ.
        let chosen = 1.0 - (delta.ln() / (f * m).ceil()).exp();
        each.max(chosen).clamp(0.0, 1.0)
    }

    /// The probability that a worker flipping each of its `m` results with
    /// probability [`Audit::share`] leaves a flipped result unchecked when
    /// each is checked with probability `p`.
    pub fn miss_each(self, m: u64, p: f64) -> f64 {
        let (f, m) = (self.share, m as f64);
        ((m * (-f * p).ln_1p()).exp() - (m * (-f).ln_1p()).exp()).max(0.0)
    }

    /// The probability that a worker flipping `⌈f·m⌉` results of its
    /// choosing leaves them all unchecked when each is checked with
    /// probability `p` (1 if the share is 0: nothing is audited).
    pub fn miss_chosen(self, m: u64, p: f64) -> f64 {
        let lies = (self.share * m as f64).ceil();
        if lies == 0.0 {
            return if m == 0 { 0.0 } else { 1.0 };
        }
        (1.0 - p).powf(lies)
    }
}

/// What the referee counts of one run to project each audited worker's
/// count of results in it: the run's results counted since it was planned,
/// those still to come, and each worker's counted on its word alone, with
/// the run's count when its first one did.
#[derive(Debug, Clone, Default)]
pub struct RunRecord {
    counted: u64,
    to_come: u64,
    alone: HashMap<WorkerId, Alone>,
}

/// One worker's results counted on its word alone in a run.
#[derive(Debug, Clone, Copy)]
struct Alone {
    /// How many.
    m: u64,
    /// The run's count just before the first of them.
    since: u64,
}

impl RunRecord {
    /// A run with `to_come` tournament results still to be counted (its
    /// current generation's outstanding games and every later generation's).
    pub fn planned(to_come: u64) -> RunRecord {
        RunRecord {
            to_come,
            ..RunRecord::default()
        }
    }

    /// Plans the rest of the run again (a generation queued, an extension):
    /// what was counted stays.
    pub fn plan(&mut self, to_come: u64) {
        self.to_come = to_come;
    }

    /// One tournament result counted, on `alone`'s word alone if `Some`.
    pub fn count(&mut self, alone: Option<&WorkerId>) {
        if let Some(w) = alone {
            let since = self.counted;
            self.alone
                .entry(w.clone())
                .or_insert(Alone { m: 0, since })
                .m += 1;
        }
        self.counted += 1;
        self.to_come = self.to_come.saturating_sub(1);
    }

    /// `worker`'s results counted on its word alone so far.
    pub fn alone(&self, worker: &WorkerId) -> u64 {
        self.alone.get(worker).map_or(0, |a| a.m)
    }

    /// The count `worker` will have reached when the run ends if it goes on
    /// taking the share of the run's results it has taken since its first
    /// that counted on its word alone (not since the run began: a worker
    /// that earned trust late, or joined late, takes its share from then).
    pub fn projected(&self, worker: &WorkerId) -> u64 {
        let Some(a) = self.alone.get(worker) else {
            return 0;
        };
        let since = self.counted - a.since;
        let share = a.m as f64 / since.max(1) as f64;
        a.m + (share * self.to_come as f64).round() as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn the_rate_holds_both_misses_to_the_bound_and_no_less_would() {
        let a = Audit::default();
        for m in [1, 2, 5, 20, 90, 320, 1500, 5000, 100_000] {
            let p = a.rate(m);
            assert!((0.0..=1.0).contains(&p), "m {m}: {p}");
            assert!(a.miss_each(m, p) <= a.miss * (1.0 + 1e-9), "m {m}");
            assert!(a.miss_chosen(m, p) <= a.miss * (1.0 + 1e-9), "m {m}");
            // A rate a little lower breaks one of them.
            if p < 1.0 {
                let lower = p * 0.99;
                assert!(
                    a.miss_each(m, lower) > a.miss || a.miss_chosen(m, lower) > a.miss,
                    "m {m}: {p} is not the least"
                );
            }
        }
    }

    #[test]
    fn the_rate_of_the_runs_that_set_the_goals() {
        let a = Audit::default();
        // A worker with 90 results of a short run is checked almost
        // always; with 5,000 (the paper's run shared by four workers), at
        // under the 3 % spot check.
        let short = a.rate(90);
        assert!((0.97..0.99).contains(&short), "{short}");
        let long = a.rate(5000);
        assert!((0.027..0.029).contains(&long), "{long}");
        // 1 % instead of 5 %: a worker flipping 1 % of 5,000 results is
        // missed with probability δ^(1/5) or so.
        let one = Audit {
            share: 0.01,
            ..Audit::default()
        };
        let missed = one.miss_each(5000, long);
        assert!((0.2..0.3).contains(&missed), "{missed}");
        assert_eq!(Audit::OFF.rate(5000), 0.0);
        assert_eq!(a.rate(0), 0.0);
    }

    #[test]
    fn values_that_make_no_audit_are_named() {
        assert_eq!(Audit::default().problem(), None);
        assert_eq!(Audit::OFF.problem().map(|_| ()), Some(()), "miss 1");
        let off = Audit {
            share: 0.0,
            miss: 0.5,
        };
        assert_eq!(off.problem(), None);
        assert!(off.is_off());
        let bad = Audit {
            share: 1.5,
            miss: 0.1,
        };
        assert!(bad.problem().unwrap().contains("1.5"));
        let bad = Audit {
            share: 0.1,
            miss: 0.0,
        };
        assert!(bad.problem().unwrap().contains("miss"));
        let nan = Audit {
            share: f64::NAN,
            miss: 0.1,
        };
        assert!(nan.problem().is_some());
    }

    #[test]
    fn a_workers_count_is_projected_from_its_share_of_the_run() {
        let (a, b) = (WorkerId::new("a"), WorkerId::new("b"));
        let mut r = RunRecord::planned(120);
        assert_eq!(r.projected(&a), 0);
        // 20 results before a's word counts alone (it was earning trust).
        for _ in 0..20 {
            r.count(None);
        }
        for i in 0..20 {
            // Then a gives one result in four on its word alone; b the
            // others, verified.
            r.count((i % 4 == 0).then_some(&a));
        }
        assert_eq!(r.alone(&a), 5);
        // 80 to come, a's share since its first 1/4: 5 + 20.
        assert_eq!(r.projected(&a), 25);
        assert_eq!(r.projected(&b), 0);
        r.plan(180);
        assert_eq!(r.projected(&a), 50);
    }

    proptest! {
        /// The rate falls as the count grows (so a result checked at the
        /// rate of an earlier count needs no top-up), and the bound holds.
        #[test]
        fn the_rate_falls_with_the_count(
            m in 1_u64..200_000,
            share in 0.001_f64..=1.0,
            miss in 1e-9_f64..0.5,
        ) {
            let a = Audit { share, miss };
            let (p, q) = (a.rate(m), a.rate(m + 1));
            prop_assert!(q <= p + 1e-12, "{p} then {q}");
            prop_assert!(a.miss_each(m, p) <= miss * (1.0 + 1e-6) + 1e-15);
            prop_assert!(a.miss_chosen(m, p) <= miss * (1.0 + 1e-6) + 1e-15);
        }
    }
}
