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
/// of the store's `games` table (whose `purpose` code for it is the
/// store's), one entry of the scheduler and one wire `GameSpec`, numbered
/// from one id space; its kind decides what its result feeds.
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

impl GameKind {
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
