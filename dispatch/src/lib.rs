//! Who plays which game, and whose word counts: the coordinator's two
//! state machines, sans-I/O (no tokio, no store, no wire types; the time
//! is an argument), so that their tests run on virtual time and the
//! engine around them only carries out what they decide.
//!
//! * [`scheduler`] — which games wait, which worker holds which, and when
//!   a lease runs out.
//! * [`referee`] — every reported result judged: votes, spot checks,
//!   ranks earned, liars quarantined; [`audit`], how many of a trusted
//!   worker's results are checked so that a run ends with none of a liar's.
//! * [`GameKind`] — what a game is played for, the one thing that tells
//!   games apart.

pub mod audit;
pub mod referee;
pub mod scheduler;

pub use ids::GameId;

use evolution::exhibition::ExhibitionKind;

/// What a game is played for: the one thing that tells games apart. Every
/// game — of a tournament, or played beside it for watchers — is one row
/// of the store's `games` table, one entry of the scheduler and one wire
/// `GameSpec`, numbered from one id space; its kind decides what its
/// result feeds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum GameKind {
    /// A game of a generation's tournament: its result feeds the fitness
    /// (docs/MODEL.md §4.2), and the generation closes when its last one is in.
    Tournament,
    /// One of a champion's tournament games played again with its replay
    /// recorded, for the dashboard.
    Replay,
    /// One game of a champion's absolute-fitness measurement against the
    /// knowledge-based controller (docs/MODEL.md §4.6).
    Absolute,
    /// One game of the §V-C evaluation of an experiment's run's final
    /// champion against the knowledge-based controller, in its world or an
    /// unseen one.
    Evaluation,
}

/// A [`GameKind`]'s code in the store's `purpose` column, as a literal:
/// `purpose!(tournament)`, `purpose!(replay)`, `purpose!(absolute)`. The
/// one definition of the codes: [`GameKind::code`] reads it, and the
/// store writes its SQL with it (`concat!("… purpose = ",
/// purpose!(tournament))`) — a literal, not a bound parameter, because
/// SQLite serves a query from a partial index (`WHERE purpose = 0`) only
/// when the query names that literal.
#[macro_export]
macro_rules! purpose {
    (tournament) => {
        0
    };
    (replay) => {
        1
    };
    (absolute) => {
        2
    };
    (evaluation) => {
        3
    };
}

impl GameKind {
    /// Its code in the store's `purpose` column: 0, 1, 2 (a small integer
    /// costs a tournament row nothing beside the column's header byte).
    pub fn code(self) -> i64 {
        match self {
            GameKind::Tournament => purpose!(tournament),
            GameKind::Replay => purpose!(replay),
            GameKind::Absolute => purpose!(absolute),
            GameKind::Evaluation => purpose!(evaluation),
        }
    }

    /// The kind a `purpose` column's code names.
    pub fn from_code(code: i64) -> Option<GameKind> {
        GameKind::ALL.into_iter().find(|k| k.code() == code)
    }

    /// Every kind.
    pub const ALL: [GameKind; 4] = [
        GameKind::Tournament,
        GameKind::Replay,
        GameKind::Absolute,
        GameKind::Evaluation,
    ];

    pub fn is_tournament(self) -> bool {
        self == GameKind::Tournament
    }
}

impl From<ExhibitionKind> for GameKind {
    fn from(kind: ExhibitionKind) -> GameKind {
        match kind {
            ExhibitionKind::Replay => GameKind::Replay,
            ExhibitionKind::Absolute => GameKind::Absolute,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_kind_has_its_own_code_and_reads_back_from_it() {
        let kinds = GameKind::ALL;
        // The codes the store writes since the games became one table:
        // they are in every database and its partial indexes (and the
        // migrations), so they never change.
        assert_eq!(kinds.map(GameKind::code), [0, 1, 2, 3]);
        for k in kinds {
            assert_eq!(GameKind::from_code(k.code()), Some(k));
        }
        assert_eq!(GameKind::from_code(4), None);
        assert_eq!(GameKind::from_code(-1), None);
        // The literal the SQL is written with is the code.
        assert_eq!(
            concat!("purpose = ", purpose!(absolute)),
            format!("purpose = {}", GameKind::Absolute.code())
        );
    }
}
