//! The identities evoctf's parts share, defined once: the core, the
//! scheduler, the store and the wire all speak these types, and only the
//! edges (a wire message, a SQL row, a URL) see the number or the text
//! inside: [`GameId`], [`RunId`], [`WorkerId`], [`GenomeId`], and
//! [`Player`] (who plays a side).
//!
//! No I/O and no dependency beside `serde`; with the `sqlx` feature, each
//! id encodes to and decodes from SQLite as the integer it is (the store
//! binds and reads ids, never their numbers).

use std::fmt;
use std::str::FromStr;

/// A numbered id: a newtype over `i64` with a private field, made with
/// `new` and read with `get` at the edges, shown and parsed as its number,
/// serialised transparently and (with `sqlx`) stored as the integer.
macro_rules! numbered_id {
    ($(#[$doc:meta])* $name:ident, $kind:literal) => {
        $(#[$doc])*
        #[derive(
            Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize,
            serde::Deserialize,
        )]
        #[serde(transparent)]
        #[cfg_attr(feature = "sqlx", derive(sqlx::Type), sqlx(transparent))]
        pub struct $name(i64);

        impl $name {
            #[doc = concat!("The ", $kind, " numbered `n`.")]
            pub const fn new(n: i64) -> $name {
                $name(n)
            }

            /// Its number, for the edges that speak numbers (the wire, a
            /// URL, a log line).
            pub const fn get(self) -> i64 {
                self.0
            }
        }

        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                self.0.fmt(f)
            }
        }

        impl FromStr for $name {
            type Err = BadId;

            fn from_str(text: &str) -> Result<$name, BadId> {
                text.parse().map($name).map_err(|_| BadId {
                    kind: concat!($kind, " id"),
                    text: text.to_string(),
                })
            }
        }
    };
}

numbered_id!(
    /// A game's id: one id space for every kind of game (a tournament's, a
    /// replay's, an absolute-fitness measurement's), numbered by the
    /// coordinator: `games.id` in the store, `game_id` on the wire.
    GameId,
    "game"
);

numbered_id!(
    /// A run's id, numbered by the store: `runs.id`, `{id}` in the API's
    /// paths, `run` in its events.
    RunId,
    "run"
);

numbered_id!(
    /// An experiment's id, numbered by the store: `experiments.id`, `{id}`
    /// of `/api/experiments/{id}`.
    ExperimentId,
    "experiment"
);

/// A worker's id: given by the coordinator at join (`w<n>-<nonce>`, the nonce drawn at random by each coordinator process), sent
/// back by the worker with every call (`worker_id` on the wire),
/// `workers.id` and `games.worker` in the store. Any text may name one;
/// only those the coordinator gave name a worker it knows.
#[derive(
    Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize,
)]
#[serde(transparent)]
#[cfg_attr(feature = "sqlx", derive(sqlx::Type), sqlx(transparent))]
pub struct WorkerId(String);

impl WorkerId {
    pub fn new(id: impl Into<String>) -> WorkerId {
        WorkerId(id.into())
    }

    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl fmt::Display for WorkerId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::borrow::Borrow<str> for WorkerId {
    fn borrow(&self) -> &str {
        &self.0
    }
}

impl From<&str> for WorkerId {
    fn from(id: &str) -> WorkerId {
        WorkerId(id.to_string())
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

/// A genome's id: the SHA-256 of its canonical `evoctf-genome/1` JSON
/// (`evolution::genome_hash` computes it), held as its 32 bytes and shown,
/// parsed and serialised as 64 lowercase hex digits; with `sqlx`, stored as
/// the 32-byte blob `genomes.hash` is. Made only from a digest or from text
/// checked to be one, so a value of this type always names a genome in the
/// right form.
#[derive(Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[cfg_attr(feature = "sqlx", derive(sqlx::Type), sqlx(transparent))]
pub struct GenomeId([u8; 32]);

impl GenomeId {
    /// The id of the SHA-256 digest `digest`.
    pub const fn from_digest(digest: [u8; 32]) -> GenomeId {
        GenomeId(digest)
    }

    /// The digest's 32 bytes.
    pub const fn as_bytes(&self) -> &[u8; 32] {
        &self.0
    }

    /// `text` as a genome id, if it is one (64 lowercase hex digits).
    pub fn parse(text: &str) -> Option<GenomeId> {
        fn digit(b: u8) -> Option<u8> {
            match b {
                b'0'..=b'9' => Some(b - b'0'),
                b'a'..=b'f' => Some(b - b'a' + 10),
                _ => None,
            }
        }
        let text = text.as_bytes();
        if text.len() != 64 {
            return None;
        }
        let mut bytes = [0u8; 32];
        for (byte, pair) in bytes.iter_mut().zip(text.chunks_exact(2)) {
            *byte = digit(pair[0])? << 4 | digit(pair[1])?;
        }
        Some(GenomeId(bytes))
    }
}

/// Text that is not a genome id.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NotAGenomeId(pub String);

impl fmt::Display for NotAGenomeId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{:?} is not a genome id (64 lowercase hex digits)",
            self.0
        )
    }
}

impl std::error::Error for NotAGenomeId {}

impl TryFrom<String> for GenomeId {
    type Error = NotAGenomeId;

    fn try_from(text: String) -> Result<GenomeId, NotAGenomeId> {
        GenomeId::parse(&text).ok_or(NotAGenomeId(text))
    }
}

impl FromStr for GenomeId {
    type Err = NotAGenomeId;

    fn from_str(text: &str) -> Result<GenomeId, NotAGenomeId> {
        GenomeId::parse(text).ok_or_else(|| NotAGenomeId(text.to_string()))
    }
}

impl serde::Serialize for GenomeId {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> serde::Deserialize<'de> for GenomeId {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<GenomeId, D::Error> {
        let text = <std::borrow::Cow<'de, str> as serde::Deserialize>::deserialize(d)?;
        GenomeId::parse(&text).ok_or_else(|| serde::de::Error::custom(NotAGenomeId(text.into())))
    }
}

impl GenomeId {
    /// The 64 lowercase hex digits, written into a buffer (what `Display`
    /// writes, without a formatting call per byte: ids are written for
    /// every game leased).
    pub fn to_hex(&self) -> [u8; 64] {
        const DIGITS: &[u8; 16] = b"0123456789abcdef";
        let mut out = [0u8; 64];
        for (i, b) in self.0.iter().enumerate() {
            out[2 * i] = DIGITS[usize::from(b >> 4)];
            out[2 * i + 1] = DIGITS[usize::from(b & 0x0f)];
        }
        out
    }
}

impl fmt::Display for GenomeId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let hex = self.to_hex();
        // Hex digits are ASCII.
        f.write_str(std::str::from_utf8(&hex).map_err(|_| fmt::Error)?)
    }
}

impl fmt::Debug for GenomeId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "GenomeId({self})")
    }
}

/// Who plays one side of a stored game: a genome, or the knowledge-based
/// controller (only in exhibition games).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Player {
    Genome(GenomeId),
    Kb,
}

impl Player {
    /// Its genome, if it is one.
    pub fn genome(&self) -> Option<&GenomeId> {
        match self {
            Player::Genome(id) => Some(id),
            Player::Kb => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbered_ids_read_back_from_their_text_and_their_json() {
        let id = GameId::new(42);
        assert_eq!(id.to_string().parse::<GameId>(), Ok(id));
        assert_eq!(serde_json::to_string(&id).unwrap(), "42");
        assert_eq!(serde_json::from_str::<GameId>("42").unwrap(), id);
        assert_eq!(id.get(), 42);
        let run = RunId::new(7);
        assert_eq!(run.to_string().parse::<RunId>(), Ok(run));
        assert_eq!(serde_json::to_string(&run).unwrap(), "7");
        assert_eq!(
            "x".parse::<RunId>().unwrap_err().to_string(),
            "\"x\" is not a run id (a whole number)"
        );
        let bad = "4x2".parse::<GameId>().unwrap_err();
        assert_eq!(bad.to_string(), "\"4x2\" is not a game id (a whole number)");
    }

    #[test]
    fn a_genome_id_is_64_lowercase_hex_digits() {
        let mut digest = [0xab; 32];
        digest[0] = 0x01;
        digest[31] = 0xf0;
        let id = GenomeId::from_digest(digest);
        let hex = format!("01{}f0", "ab".repeat(30));
        assert_eq!(id.to_string(), hex);
        assert_eq!(format!("{id:?}"), format!("GenomeId({hex})"));
        assert_eq!(id.as_bytes(), &digest);
        assert_eq!(GenomeId::parse(&hex), Some(id));
        assert_eq!(hex.parse::<GenomeId>(), Ok(id));
        let json = serde_json::to_string(&id).unwrap();
        assert_eq!(json, format!("{hex:?}"));
        assert_eq!(serde_json::from_str::<GenomeId>(&json).unwrap(), id);
        for bad in [
            "",
            "kb",
            &"AB".repeat(32),
            &"ab".repeat(31),
            &format!("{}g", "a".repeat(63)),
        ] {
            assert_eq!(GenomeId::parse(bad), None, "{bad:?}");
            assert!(serde_json::from_str::<GenomeId>(&format!("{bad:?}")).is_err());
        }
        assert_eq!(
            "kb".parse::<GenomeId>().unwrap_err().to_string(),
            "\"kb\" is not a genome id (64 lowercase hex digits)"
        );
        assert_eq!(Player::Kb.genome(), None);
        assert_eq!(Player::Genome(id).genome(), Some(&id));
        // Every byte value, as `{:02x}` writes it.
        for b in 0..=255u8 {
            let id = GenomeId::from_digest([b; 32]);
            assert_eq!(id.to_string(), format!("{b:02x}").repeat(32));
            assert_eq!(GenomeId::parse(&id.to_string()), Some(id));
        }
    }
}
