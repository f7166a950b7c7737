//! The identities evoctf's parts share, defined once: the core, the
//! scheduler, the store and the wire all speak these types, and only the
//! edges (a wire message, a SQL row, a URL) see the number inside.
//!
//! No I/O and no dependency beside `serde`; with the `sqlx` feature, each
//! id encodes to and decodes from SQLite as the integer it is (the store
//! binds and reads ids, never their numbers).

use std::fmt;
use std::str::FromStr;

/// A game's id: one id space for every kind of game (a tournament's, a
/// replay's, an absolute-fitness measurement's), numbered by the
/// coordinator: `games.id` in the store, `game_id` on the wire.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize,
)]
#[serde(transparent)]
#[cfg_attr(feature = "sqlx", derive(sqlx::Type), sqlx(transparent))]
pub struct GameId(i64);

impl GameId {
    /// The game numbered `n` (the coordinator numbers games; a wire
    /// message or a row names one by its number).
    pub const fn new(n: i64) -> GameId {
        GameId(n)
    }

    /// Its number, for the edges that speak numbers (the wire, a URL).
    pub const fn get(self) -> i64 {
        self.0
    }

    /// The id after this one.
    pub const fn next(self) -> GameId {
        GameId(self.0 + 1)
    }
}

impl fmt::Display for GameId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.0.fmt(f)
    }
}

/// Text that is not an id of the kind asked for.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BadId {
    /// What it should have been (`"game id"`).
    pub kind: &'static str,
    pub text: String,
}

impl fmt::Display for BadId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:?} is not a {} (a whole number)", self.text, self.kind)
    }
}

impl std::error::Error for BadId {}

impl FromStr for GameId {
    type Err = BadId;

    fn from_str(text: &str) -> Result<GameId, BadId> {
        text.parse().map(GameId).map_err(|_| BadId {
            kind: "game id",
            text: text.to_string(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_game_id_reads_back_from_its_text_and_its_json() {
        let id = GameId::new(42);
        assert_eq!(id.to_string().parse::<GameId>(), Ok(id));
        assert_eq!(serde_json::to_string(&id).unwrap(), "42");
        assert_eq!(serde_json::from_str::<GameId>("42").unwrap(), id);
        assert_eq!(id.next().get(), 43);
        let bad = "4x2".parse::<GameId>().unwrap_err();
        assert_eq!(bad.to_string(), "\"4x2\" is not a game id (a whole number)");
    }
}
