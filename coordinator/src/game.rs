//! What a game is played for: the one thing that tells games apart. Every
//! game — of a tournament, or played beside it for watchers — is one row
//! of the store's `games` table, one entry of the scheduler and one wire
//! `GameSpec`, numbered from one id space; its kind decides what its
//! result feeds.

use evolution::exhibition::ExhibitionKind;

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
}

impl GameKind {
    /// Its name in the store's `purpose` column.
    pub fn purpose(self) -> &'static str {
        match self {
            GameKind::Tournament => "tournament",
            GameKind::Replay => "replay",
            GameKind::Absolute => "absolute",
        }
    }

    /// The kind a `purpose` column names.
    pub fn from_purpose(purpose: &str) -> Option<GameKind> {
        match purpose {
            "tournament" => Some(GameKind::Tournament),
            "replay" => Some(GameKind::Replay),
            "absolute" => Some(GameKind::Absolute),
            _ => None,
        }
    }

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
    fn a_kind_reads_back_from_its_purpose() {
        for kind in [GameKind::Tournament, GameKind::Replay, GameKind::Absolute] {
            assert_eq!(GameKind::from_purpose(kind.purpose()), Some(kind));
        }
        assert_eq!(GameKind::from_purpose("kb"), None);
    }
}
