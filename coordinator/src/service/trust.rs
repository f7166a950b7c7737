//! Whose word counts: a worker's trust, the spot checks of trusted
//! workers' results, who decides a disagreement, and what becomes of a
//! worker that lied (docs/RELIABILITY.md, "Result verification").

use super::*;

#[derive(Debug, Clone, Copy)]
pub(super) struct Trust {
    pub(super) rank: Rank,
    /// Results it gave that another worker agreed with.
    pub(super) agreed: u32,
}

/// How results are checked (docs/RELIABILITY.md, "Result verification").
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Verification {
    /// Results of an external worker that another worker must agree with
    /// before its word counts alone (0: trusted when it joins).
    pub trust_after: u32,
    /// The share of a trusted external worker's results that are checked
    /// all the same, chosen by the coordinator (0..=1).
    pub spot_check: f64,
}

impl Default for Verification {
    fn default() -> Verification {
        Verification {
            trust_after: 10,
            spot_check: 0.03,
        }
    }
}

/// Whether the result of `game` from `worker` is spot-checked: a keyed
/// hash (SplitMix64 of the database's verification seed, the game and the
/// worker), below `rate`. Reproducible for a database, unknown to workers,
/// independent of arrival order.
pub(super) fn spot_checked(seed: u64, game: i64, worker: &str, rate: f64) -> bool {
    fn mix(mut z: u64) -> u64 {
        z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    let mut h = mix(seed ^ mix(game as u64));
    for b in worker.bytes() {
        h = mix(h ^ u64::from(b));
    }
    ((h >> 11) as f64 / (1u64 << 53) as f64) < rate
}

/// The result that stands among `votes`, if one does yet: a local
/// worker's (the coordinator's own word); else the one two workers agree
/// on, provided the group includes a worker of the best rank among the
/// voters (untrusted workers do not outvote a trusted one) and, if all are
/// untrusted, no better-ranked worker is live to play the game (two of them
/// could be in league, and could both have held the game before the first
/// result came in, as a copy or after an expired lease). When no other
/// worker is live to play it, plain majority decides.
pub(super) fn decide(s: &State, votes: &[(String, Outcome)], now: Instant) -> Option<Outcome> {
    let rank = |w: &str| s.trust.get(w).map_or(Rank::Untrusted, |t| t.rank);
    if let Some((_, o)) = votes.iter().find(|(w, _)| rank(w) == Rank::Local) {
        // Alone it proves nothing new: it is a check only beside another.
        return (votes.len() > 1).then_some(*o);
    }
    let voters: Vec<&str> = votes.iter().map(|(w, _)| w.as_str()).collect();
    let best_voter = votes.iter().map(|(w, _)| rank(w)).max()?;
    let strict = match s.sched.best_live_rank(&voters, now) {
        None => false,
        Some(other) if best_voter == Rank::Untrusted && other > Rank::Untrusted => return None,
        Some(_) => true,
    };
    votes
        .iter()
        .find(|(_, o)| {
            let mut group = votes.iter().filter(|(_, p)| p == o);
            let count = group.clone().count();
            count >= 2 && (!strict || group.any(|(w, _)| rank(w) == best_voter))
        })
        .map(|(_, o)| *o)
}

/// Two of `votes` agree on `agreed`: whoever said so is credited, whoever
/// said otherwise is quarantined.
pub(super) fn settle_votes(
    s: &mut State,
    votes: &[(String, Outcome)],
    agreed: Outcome,
    game: GameId,
    c: &Coordinator,
) {
    for (w, said) in votes {
        if *said == agreed {
            credit(s, w, c.verification.trust_after);
        } else {
            let reason = format!("its result for game {game} disagreed with two other workers'");
            quarantine(s, w, reason, &c.counters);
        }
    }
}

/// `worker` gave a result another worker agreed with: after `trust_after`
/// of them, an untrusted worker's word counts alone.
fn credit(s: &mut State, worker: &str, trust_after: u32) {
    let Some(t) = s.trust.get_mut(worker) else {
        return;
    };
    t.agreed += 1;
    if t.rank == Rank::Untrusted && t.agreed >= trust_after {
        t.rank = Rank::Trusted;
        s.sched.set_rank(worker, Rank::Trusted);
        tracing::info!(worker, agreed = t.agreed, "worker trusted");
    }
}

/// Quarantines `worker`: its calls are refused from now on, its leases
/// and held results are void, and the driver discards what it said.
fn quarantine(s: &mut State, worker: &str, reason: String, counters: &Counters) {
    if s.quarantined.contains_key(worker) {
        return;
    }
    tracing::error!(worker, reason = %reason, "worker quarantined");
    counters.quarantined.fetch_add(1, Ordering::Relaxed);
    s.trust.remove(worker);
    s.sched.quarantine(worker);
    for votes in s.votes.values_mut() {
        votes.retain(|(w, _)| w != worker);
    }
    s.votes.retain(|_, v| !v.is_empty());
    // A check of its own result is moot (the result is discarded); a check
    // it gave no longer counts.
    let moot: Vec<GameId> = s
        .checks
        .iter()
        .filter(|(_, c)| c.first().is_some_and(|(w, _)| w == worker))
        .map(|(id, _)| *id)
        .collect();
    for id in moot {
        s.checks.remove(&id);
        s.sched.forget_game(id);
    }
    for check in s.checks.values_mut() {
        check.retain(|(w, _)| w != worker);
    }
    s.quarantined.insert(worker.to_string(), reason.clone());
    s.quarantine_due.push((worker.to_string(), reason));
}

#[cfg(test)]
mod tests {
    use super::*;

    fn outcome(winner: arena::Winner) -> Outcome {
        let team = arena::TeamStats {
            best_distance: 1.0,
            stuck: false,
            saturated: false,
        };
        Outcome {
            winner,
            ticks: 10,
            red: team,
            green: team,
        }
    }

    /// Workers of the given ranks, all live at `now`.
    fn state(workers: &[(&str, Rank)], now: Instant) -> State {
        let mut s = State::new(Duration::from_secs(30));
        for (w, rank) in workers {
            s.sched.join(w, 1, *rank, now);
            s.trust.insert(
                w.to_string(),
                Trust {
                    rank: *rank,
                    agreed: 0,
                },
            );
        }
        s
    }

    fn votes(v: &[(&str, Outcome)]) -> Vec<(String, Outcome)> {
        v.iter().map(|(w, o)| (w.to_string(), *o)).collect()
    }

    #[test]
    fn who_decides_a_disagreement() {
        use Rank::*;
        let now = Instant::now();
        let (truth, lie) = (outcome(arena::Winner::Red), outcome(arena::Winner::Green));
        let s = state(
            &[
                ("u1", Untrusted),
                ("u2", Untrusted),
                ("t", Trusted),
                ("l", Local),
            ],
            now,
        );
        // A local worker's word decides, but not alone.
        assert_eq!(decide(&s, &votes(&[("l", truth)]), now), None);
        assert_eq!(
            decide(&s, &votes(&[("u1", lie), ("u2", lie), ("l", truth)]), now),
            Some(truth)
        );
        // Two untrusted workers do not decide while a better one is live.
        assert_eq!(decide(&s, &votes(&[("u1", lie), ("u2", lie)]), now), None);
        // Untrusted workers do not outvote a trusted one while another
        // worker is live to play the game.
        assert_eq!(
            decide(&s, &votes(&[("t", truth), ("u1", lie), ("u2", lie)]), now),
            None
        );
        assert_eq!(
            decide(&s, &votes(&[("t", truth), ("u1", truth)]), now),
            Some(truth)
        );
        // Untrusted workers alone, nobody better: two that agree decide.
        let alone = state(
            &[("u1", Untrusted), ("u2", Untrusted), ("u3", Untrusted)],
            now,
        );
        assert_eq!(
            decide(&alone, &votes(&[("u1", lie), ("u2", truth)]), now),
            None,
            "no majority yet"
        );
        assert_eq!(
            decide(
                &alone,
                &votes(&[("u1", lie), ("u2", truth), ("u3", truth)]),
                now
            ),
            Some(truth)
        );
        // Once nobody else is live to play it, plain majority decides.
        let last = state(&[("t", Trusted), ("u1", Untrusted), ("u2", Untrusted)], now);
        assert_eq!(
            decide(
                &last,
                &votes(&[("t", lie), ("u1", truth), ("u2", truth)]),
                now
            ),
            Some(truth)
        );
    }

    #[test]
    fn spot_checks_come_at_the_rate_and_depend_on_the_seed() {
        let share = |seed| {
            (0..20_000)
                .filter(|g| spot_checked(seed, *g, "w1-abc", 0.03))
                .count() as f64
                / 20_000.0
        };
        let (a, b) = (share(1), share(2));
        assert!(
            (0.025..0.035).contains(&a) && (0.025..0.035).contains(&b),
            "{a} {b}"
        );
        let picks = |seed| -> Vec<i64> {
            (0..2000)
                .filter(|g| spot_checked(seed, *g, "w1-abc", 0.03))
                .collect()
        };
        assert_eq!(picks(1), picks(1), "reproducible");
        assert_ne!(picks(1), picks(2), "another database, other games");
        assert!(!spot_checked(1, 5, "w", 0.0) && spot_checked(1, 5, "w", 1.0));
    }
}
