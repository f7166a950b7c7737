//! The names of a game's parts as the coordinator speaks them: what a
//! game is played for ([`GameKind`], defined in `dispatch`), its id
//! ([`GameId`], defined in `ids`), a genome's id and who plays a side.

pub use dispatch::GameKind;
pub use ids::GameId;

/// A genome's id: the SHA-256 of its canonical `evoctf-genome/1` JSON,
/// as 64 lowercase hex digits (`evolution::genome_hash`). Made only from a
/// genome or from text checked to be one, so a value of this type always
/// names a genome in the right form.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize)]
#[serde(transparent)]
pub struct GenomeId(String);

impl GenomeId {
    /// The id of `genome`.
    pub fn of(genome: &neural::Genome) -> GenomeId {
        GenomeId(evolution::genome_hash(genome))
    }

    /// `text` as a genome id, if it is one (64 lowercase hex digits).
    pub fn parse(text: &str) -> Option<GenomeId> {
        (text.len() == 64 && text.bytes().all(|b| matches!(b, b'0'..=b'9' | b'a'..=b'f')))
            .then(|| GenomeId(text.to_string()))
    }

    pub fn as_str(&self) -> &str {
        &self.0
    }
}

/// Text that is not a genome id.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0:?} is not a genome id (64 lowercase hex digits)")]
pub struct NotAGenomeId(pub String);

impl TryFrom<String> for GenomeId {
    type Error = NotAGenomeId;

    fn try_from(text: String) -> Result<GenomeId, NotAGenomeId> {
        GenomeId::parse(&text).ok_or(NotAGenomeId(text))
    }
}

impl std::fmt::Display for GenomeId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::borrow::Borrow<str> for GenomeId {
    fn borrow(&self) -> &str {
        &self.0
    }
}

impl AsRef<str> for GenomeId {
    fn as_ref(&self) -> &str {
        &self.0
    }
}

/// Who plays one side of a game: a genome, or the knowledge-based
/// controller (only in exhibition games; the wire names it `kb`).
#[derive(Debug, Clone, PartialEq, Eq)]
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

    /// How the wire names it.
    pub fn wire(&self) -> &str {
        match self {
            Player::Genome(id) => id.as_str(),
            Player::Kb => proto::KB,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_kind_reads_back_from_its_code() {
        for kind in [GameKind::Tournament, GameKind::Replay, GameKind::Absolute] {
            assert_eq!(GameKind::from_code(kind.code()), Some(kind));
        }
        assert_eq!(GameKind::from_code(3), None);
    }

    #[test]
    fn a_genome_id_is_64_lowercase_hex_digits() {
        use rand::SeedableRng;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let genome = neural::random_genome(5, 2, &neural::InitConfig::default(), &mut rng).unwrap();
        let of = GenomeId::of(&genome);
        assert_eq!(GenomeId::parse(of.as_str()), Some(of));
        let id = "ab".repeat(32);
        assert_eq!(
            GenomeId::parse(&id).map(|g| g.to_string()),
            Some(id.clone())
        );
        for bad in [
            "",
            "kb",
            &"AB".repeat(32),
            &"ab".repeat(31),
            &format!("{}g", "a".repeat(63)),
        ] {
            assert_eq!(GenomeId::parse(bad), None, "{bad:?}");
        }
        assert_eq!(Player::Kb.wire(), proto::KB);
        assert_eq!(Player::Genome(GenomeId::parse(&id).unwrap()).wire(), id);
    }
}
