//! The names of a game's parts as the coordinator speaks them: what a
//! game is played for ([`GameKind`], defined in `dispatch`), its id and a
//! genome's ([`GameId`], [`GenomeId`]) and who plays a side ([`Player`]),
//! defined in `ids`; and how the wire names a player.

pub use dispatch::GameKind;
pub use ids::{ExperimentId, GameId, GenomeId, NotAGenomeId, Player, RunId, WorkerId};

/// How the wire names `player`: its genome's id, or `kb`.
pub fn wire(player: &Player) -> String {
    match player {
        Player::Genome(id) => id.to_string(),
        Player::Kb => proto::KB.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_id_of_a_genome_is_the_hash_of_its_json() {
        use rand::SeedableRng;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let genome = neural::random_genome(5, 2, &neural::InitConfig::default(), &mut rng).unwrap();
        let id = evolution::genome_hash(&genome);
        assert_eq!(id, evolution::json_hash(&genome.to_json()));
        assert_eq!(wire(&Player::Kb), proto::KB);
        assert_eq!(wire(&Player::Genome(id)), id.to_string());
        assert_eq!(wire(&Player::Genome(id)).parse(), Ok(id));
    }
}
