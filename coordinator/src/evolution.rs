//! The paper's generational cycle (§IV; SPEC §4), sans I/O: run
//! configuration, the tournament, the bimodal fitness (Eq. 6–8, Table 1),
//! selection and replacement, ancestor elitism, per-generation statistics.
//!
//! Every random choice of generation `g` comes from RNGs seeded with
//! `derive_seed(derive_seed(run seed, g), stream)` — never from state carried
//! in memory, the clock or the order results arrive in — so a run is a pure
//! function of its configuration.

use arena::{GameConfig, Outcome, Team, World, WorldSpec, derive_seed};
use neural::{Genome, InitConfig, MutationConfig, mutate, random_genome};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

/// Bimodal fitness constants (Eq. 7–8).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FitnessConfig {
    /// α of Eq. 8: fitness lost per metre short of `D`. Default 1.
    pub alpha: f64,
    /// `s` of Eq. 7: penalty per game in which a robot of the team got
    /// stuck. Default 1.
    pub stuck_penalty: f64,
    /// `m` of Eq. 7: penalty per game in which the controller commanded a
    /// wheel beyond its range. Default 1.
    pub saturation_penalty: f64,
}

impl Default for FitnessConfig {
    fn default() -> Self {
        FitnessConfig {
            alpha: 1.0,
            stuck_penalty: 1.0,
            saturation_penalty: 1.0,
        }
    }
}

/// Absolute fitness against the knowledge-based controller (SPEC §4).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AbsoluteFitnessConfig {
    /// Every this many generations (0 = off). Default 10.
    pub every: u32,
    /// Games per measurement. Default 40.
    pub games: u32,
}

impl Default for AbsoluteFitnessConfig {
    fn default() -> Self {
        AbsoluteFitnessConfig {
            every: 10,
            games: 40,
        }
    }
}

/// A run's configuration. Every field is optional; the defaults are the
/// paper's experiment: 20 controllers, 500 generations, the `fig6` maze,
/// three robots a side, 30 sectors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RunConfig {
    pub name: String,
    pub seed: u64,
    /// Population size P: even, 2..=1000. Default 20.
    pub population: usize,
    /// Generations to evolve, 1..=1000000. Default 500.
    pub generations: u32,
    pub world: WorldSpec,
    pub game: GameConfig,
    pub fitness: FitnessConfig,
    pub mutation: MutationConfig,
    /// Shape of the random initial genomes.
    pub init: InitConfig,
    pub absolute_fitness: AbsoluteFitnessConfig,
    /// Genomes (ids from `POST /api/genomes` or an earlier run) that take the
    /// first places of the initial population; the rest is random. So a
    /// user can continue evolving from an exported champion.
    pub seed_genomes: Vec<String>,
    /// Record the champion's two games of every generation as replays (for
    /// the dashboard). Default true.
    pub replays: bool,
}

impl Default for RunConfig {
    fn default() -> Self {
        RunConfig {
            name: "paper".into(),
            seed: 1,
            population: 20,
            generations: 500,
            world: WorldSpec::default(),
            game: GameConfig::default(),
            fitness: FitnessConfig::default(),
            mutation: MutationConfig::default(),
            init: InitConfig::default(),
            absolute_fitness: AbsoluteFitnessConfig::default(),
            seed_genomes: Vec::new(),
            replays: true,
        }
    }
}

/// A configuration value out of range; names the field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {reason}")]
pub struct ConfigError {
    pub field: String,
    pub reason: String,
}

fn config_error(field: impl Into<String>, reason: impl Into<String>) -> ConfigError {
    ConfigError {
        field: field.into(),
        reason: reason.into(),
    }
}

impl RunConfig {
    /// Checks every field; the world must exist and have room for the game.
    pub fn validate(&self) -> Result<World, ConfigError> {
        if self.name.trim().is_empty() || self.name.len() > 200 {
            return Err(config_error("name", "must be 1 to 200 characters"));
        }
        if self.population < 2 || self.population > 1000 || self.population % 2 != 0 {
            return Err(config_error(
                "population",
                format!(
                    "must be an even number within 2..=1000, found {}",
                    self.population
                ),
            ));
        }
        if !(1..=1_000_000).contains(&self.generations) {
            return Err(config_error(
                "generations",
                format!("must be within 1..=1000000, found {}", self.generations),
            ));
        }
        self.game
            .validate()
            .map_err(|e| config_error(e.field, e.reason))?;
        for (field, v) in [
            ("fitness.alpha", self.fitness.alpha),
            ("fitness.stuck_penalty", self.fitness.stuck_penalty),
            (
                "fitness.saturation_penalty",
                self.fitness.saturation_penalty,
            ),
        ] {
            if !(0.0..=1000.0).contains(&v) {
                return Err(config_error(
                    field,
                    format!("must be within 0..=1000, found {v}"),
                ));
            }
        }
        self.mutation
            .validate()
            .map_err(|e| config_error(format!("mutation.{}", e.field), e.reason))?;
        self.init
            .validate()
            .map_err(|e| config_error(format!("init.{}", e.field), e.reason))?;
        if self.absolute_fitness.games > 10_000 {
            return Err(config_error(
                "absolute_fitness.games",
                format!(
                    "must be at most 10000, found {}",
                    self.absolute_fitness.games
                ),
            ));
        }
        if self.seed_genomes.len() > self.population {
            return Err(config_error(
                "seed_genomes",
                format!(
                    "{} genomes for a population of {}",
                    self.seed_genomes.len(),
                    self.population
                ),
            ));
        }
        for (i, h) in self.seed_genomes.iter().enumerate() {
            if h.len() != 64 || !h.bytes().all(|b| b.is_ascii_hexdigit()) {
                return Err(config_error(
                    format!("seed_genomes[{i}]"),
                    format!("{h:?} is not a genome id (64 hex digits)"),
                ));
            }
        }
        let world =
            World::from_spec(&self.world).map_err(|e| config_error("world", e.to_string()))?;
        arena::Placement::draw(&world, self.game.robots_per_team, self.seed)
            .map_err(|e| config_error("world", e.to_string()))?;
        Ok(world)
    }
}

/// The content hash naming a genome: SHA-256 of its canonical
/// `evoctf-genome/1` JSON (without metadata), in hex.
pub fn genome_hash(genome: &Genome) -> String {
    json_hash(&genome.to_json())
}

/// The content hash of a genome's canonical JSON (`Genome::to_json`), for
/// callers that have the JSON already.
pub fn json_hash(canonical: &str) -> String {
    let digest = Sha256::digest(canonical.as_bytes());
    digest.iter().map(|b| format!("{b:02x}")).collect()
}

/// Random streams of one generation.
#[derive(Clone, Copy)]
enum Stream {
    Initial = 1,
    Opponents = 2,
    GameSeeds = 3,
    Mutation = 4,
}

fn rng(run_seed: u64, generation: u32, stream: Stream) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(derive_seed(
        derive_seed(run_seed, u64::from(generation)),
        stream as u64,
    ))
}

/// The initial population (generation 0): the `seeds` first (the genomes
/// named by `seed_genomes`), then random genomes. The random ones are the
/// same whether or not there are seeds (slot i always draws the i-th
/// genome of the stream), so seeding changes only the seeded slots.
pub fn initial_population(
    config: &RunConfig,
    seeds: &[Genome],
) -> Result<Vec<Genome>, neural::GenomeError> {
    let mut rng = rng(config.seed, 0, Stream::Initial);
    let mut population = Vec::with_capacity(config.population);
    for slot in 0..config.population {
        let random = random_genome(config.game.inputs(), 2, &config.init, &mut rng)?;
        population.push(seeds.get(slot).cloned().unwrap_or(random));
    }
    Ok(population)
}

/// One tournament game: individual `slot` against its drawn opponent, on
/// leg 0 with `slot` red, on leg 1 (the reciprocal game) with `slot` green.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PlannedGame {
    pub slot: usize,
    pub leg: u8,
    pub red: usize,
    pub green: usize,
    pub seed: u64,
}

/// The tournament of generation `g` (SPEC §4, step 1): each individual `p`
/// gets an opponent `q ≠ p` drawn uniformly, and they play two reciprocal
/// games (the same seed, colours swapped). `2P` games; `p`'s fitness comes
/// from its own two only.
pub fn tournament(run_seed: u64, generation: u32, population: usize) -> Vec<PlannedGame> {
    let mut opponents = rng(run_seed, generation, Stream::Opponents);
    let mut seeds = rng(run_seed, generation, Stream::GameSeeds);
    let mut games = Vec::with_capacity(2 * population);
    for p in 0..population {
        let mut q = opponents.random_range(0..population - 1);
        if q >= p {
            q += 1;
        }
        let seed = seeds.random::<u64>();
        games.push(PlannedGame {
            slot: p,
            leg: 0,
            red: p,
            green: q,
            seed,
        });
        games.push(PlannedGame {
            slot: p,
            leg: 1,
            red: q,
            green: p,
            seed,
        });
    }
    games
}

/// `F_mode2` (Table 1, as SPEC §4 reads it) from `p`'s two results.
pub fn mode2(wins: u32, draws: u32, losses: u32) -> f64 {
    match (wins, draws, losses) {
        (2, _, _) => 3.0,
        (1, 1, _) => 1.0,
        (1, _, 1) => 0.5,
        _ => 0.0,
    }
}

/// `F(p) = F_mode2(p) ⊕ F_mode1(p)` (Eq. 6–8) from the two games of `p`:
/// `as_red` (leg 0) and `as_green` (leg 1). `big_d` is the world's `D`.
pub fn fitness(config: &FitnessConfig, big_d: f64, as_red: &Outcome, as_green: &Outcome) -> f64 {
    let (mut wins, mut draws, mut losses) = (0, 0, 0);
    for (o, side) in [(as_red, Team::Red), (as_green, Team::Green)] {
        match o.winner {
            arena::Winner::Draw => draws += 1,
            w if (w == arena::Winner::Red) == (side == Team::Red) => wins += 1,
            _ => losses += 1,
        }
    }
    let f2 = mode2(wins, draws, losses);
    if f2 > 0.0 {
        return f2;
    }
    // Mode 1 (Eq. 7): d is the best robot's largest distance from its start,
    // averaged over the two games (Reading).
    let red = as_red.team(Team::Red);
    let green = as_green.team(Team::Green);
    let d = 0.5 * (f64::from(red.best_distance) + f64::from(green.best_distance));
    let f_dist = if d < big_d {
        -config.alpha * (big_d - d)
    } else {
        0.0
    };
    let stuck = f64::from(u8::from(red.stuck) + u8::from(green.stuck));
    let saturated = f64::from(u8::from(red.saturated) + u8::from(green.saturated));
    f_dist - config.stuck_penalty * stuck - config.saturation_penalty * saturated
}

/// Slots from fittest to least fit; ties go to the lower slot, so the order
/// is a function of the fitness values alone.
pub fn rank(fitness: &[f64]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..fitness.len()).collect();
    order.sort_by(|&a, &b| fitness[b].total_cmp(&fitness[a]).then(a.cmp(&b)));
    order
}

/// Per-generation statistics (the paper's Fig. 5).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GenerationStats {
    pub best: f64,
    pub mean: f64,
    pub poorest: f64,
    /// Tournament games that ended in a capture (won by a member of the
    /// population).
    pub wins: u32,
    /// Individuals with positive fitness (at `P/2` and above, selection is
    /// purely win/lose based).
    pub positive: u32,
    /// Slot of the fittest individual.
    pub champion: usize,
}

pub fn statistics(fitness: &[f64], outcomes: &[Outcome]) -> GenerationStats {
    let order = rank(fitness);
    GenerationStats {
        best: fitness[order[0]],
        mean: fitness.iter().sum::<f64>() / fitness.len() as f64,
        poorest: fitness[order[order.len() - 1]],
        wins: outcomes
            .iter()
            .filter(|o| o.winner != arena::Winner::Draw)
            .count() as u32,
        positive: fitness.iter().filter(|f| **f > 0.0).count() as u32,
        champion: order[0],
    }
}

/// Where a member of the next generation comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Origin {
    /// Unchanged from this slot of the generation before.
    Survivor(usize),
    /// A mutated copy of the genome in this slot of the generation before.
    Offspring(usize),
    /// The ancestor of ancestor elitism.
    Ancestor,
}

/// Selection and replacement (SPEC §4, steps 3–4): the fittest half
/// survive unchanged, in rank order; each produces one mutated offspring,
/// in the same order; the offspring replace the least fit half. Then the
/// `ancestor` (the fittest of generation `g − 2`, when there is one) takes
/// the place of the least fit offspring unless it is already in the new
/// population. Each new member comes with its origin.
pub fn next_generation<G: std::borrow::Borrow<Genome>>(
    run_seed: u64,
    generation: u32,
    population: &[G],
    fitness: &[f64],
    mutation: &MutationConfig,
    ancestor: Option<&Genome>,
) -> Vec<(Origin, Genome)> {
    let order = rank(fitness);
    let half = population.len() / 2;
    let mut rng = rng(run_seed, generation, Stream::Mutation);
    let mut next: Vec<(Origin, Genome)> = order[..half]
        .iter()
        .map(|&i| (Origin::Survivor(i), population[i].borrow().clone()))
        .collect();
    for &i in &order[..half] {
        next.push((
            Origin::Offspring(i),
            mutate(population[i].borrow(), mutation, &mut rng),
        ));
    }
    if let Some(ancestor) = ancestor {
        if !next.iter().any(|(_, g)| g == ancestor) {
            let last = next.len() - 1;
            next[last] = (Origin::Ancestor, ancestor.clone());
        }
    }
    next
}

#[cfg(test)]
mod tests {
    use super::*;
    use arena::{TeamStats, Winner};

    fn stats(best_distance: f32, stuck: bool, saturated: bool) -> TeamStats {
        TeamStats {
            best_distance,
            stuck,
            saturated,
        }
    }

    fn game(winner: Winner) -> Outcome {
        Outcome {
            winner,
            ticks: 100,
            red: stats(1.0, false, false),
            green: stats(1.0, false, false),
        }
    }

    const CFG: FitnessConfig = FitnessConfig {
        alpha: 1.0,
        stuck_penalty: 0.5,
        saturation_penalty: 0.25,
    };

    #[test]
    fn table_1_every_row() {
        use Winner::*;
        // p is red in the first game and green in the second.
        let cases = [
            ((Red, Green), 3.0),  // two wins
            ((Red, Draw), 1.0),   // a win and a draw
            ((Draw, Green), 1.0), // a draw and a win
            ((Red, Red), 0.5),    // a win and a loss
            ((Green, Green), 0.5),
        ];
        for ((a, b), want) in cases {
            assert_eq!(fitness(&CFG, 2.5, &game(a), &game(b)), want, "{a:?} {b:?}");
        }
        // No win: mode 1 decides (d = 1, D = 2.5).
        for (a, b) in [(Draw, Draw), (Green, Draw), (Green, Red)] {
            assert_eq!(fitness(&CFG, 2.5, &game(a), &game(b)), -1.5, "{a:?} {b:?}");
        }
        assert_eq!(mode2(0, 2, 0), 0.0);
    }

    #[test]
    fn mode_1_with_each_penalty() {
        let mut red_game = game(Winner::Draw);
        let mut green_game = game(Winner::Draw);
        // Only p's own team counts: red in the first game, green in the second.
        red_game.red = stats(2.0, false, false);
        red_game.green = stats(9.0, true, true);
        green_game.green = stats(1.0, false, false);
        green_game.red = stats(9.0, true, true);
        // d = (2 + 1) / 2 = 1.5, F_dist = −1 · (2.5 − 1.5).
        assert_eq!(fitness(&CFG, 2.5, &red_game, &green_game), -1.0);
        red_game.red.stuck = true;
        assert_eq!(fitness(&CFG, 2.5, &red_game, &green_game), -1.5);
        green_game.green.stuck = true;
        assert_eq!(fitness(&CFG, 2.5, &red_game, &green_game), -2.0);
        green_game.green.saturated = true;
        assert_eq!(fitness(&CFG, 2.5, &red_game, &green_game), -2.25);
        // Far enough: F_dist = 0, only the penalties remain.
        red_game.red.best_distance = 3.0;
        green_game.green.best_distance = 3.0;
        assert_eq!(fitness(&CFG, 2.5, &red_game, &green_game), -1.25);
        // ⊕: a win (and here a draw) discards every mode-1 penalty.
        red_game.winner = Winner::Red;
        assert_eq!(fitness(&CFG, 2.5, &red_game, &green_game), 1.0);
    }

    #[test]
    fn ranking_breaks_ties_by_slot() {
        assert_eq!(rank(&[1.0, 3.0, 1.0, -2.0, 3.0]), vec![1, 4, 0, 2, 3]);
    }

    #[test]
    fn tournament_pairs_everyone_with_someone_else() {
        for seed in 0..20 {
            let games = tournament(seed, 3, 6);
            assert_eq!(games.len(), 12);
            for pair in games.chunks(2) {
                let (a, b) = (pair[0], pair[1]);
                assert_eq!((a.slot, a.leg, b.slot, b.leg), (a.red, 0, a.red, 1));
                assert_ne!(a.red, a.green);
                assert_eq!((a.red, a.green), (b.green, b.red), "reciprocal");
                assert_eq!(a.seed, b.seed, "same places");
            }
            assert_eq!(games, tournament(seed, 3, 6), "a function of (seed, g)");
        }
        assert_ne!(tournament(1, 3, 20), tournament(1, 4, 20));
    }

    fn genomes(n: usize) -> Vec<Genome> {
        let config = RunConfig {
            population: n,
            ..RunConfig::default()
        };
        initial_population(&config, &[]).unwrap()
    }

    #[test]
    fn the_fittest_half_survives_and_breeds() {
        let pop = genomes(6);
        let fitness = [0.0, 3.0, -1.0, 0.5, -2.0, 1.0];
        let bred = next_generation(1, 0, &pop, &fitness, &MutationConfig::default(), None);
        let origins: Vec<Origin> = bred.iter().map(|(o, _)| *o).collect();
        use Origin::{Offspring, Survivor};
        assert_eq!(
            origins,
            [
                Survivor(1),
                Survivor(5),
                Survivor(3),
                Offspring(1),
                Offspring(5),
                Offspring(3)
            ]
        );
        let next: Vec<Genome> = bred.into_iter().map(|(_, g)| g).collect();
        assert_eq!(
            &next[..3],
            &[pop[1].clone(), pop[5].clone(), pop[3].clone()]
        );
        // Offspring are mutated copies, deterministic in (seed, g).
        let again = next_generation(1, 0, &pop, &fitness, &MutationConfig::default(), None);
        assert_eq!(next, again.into_iter().map(|(_, g)| g).collect::<Vec<_>>());
        assert!(next[3..].iter().all(|c| !pop.contains(c)));
    }

    #[test]
    fn ancestor_elitism_replaces_the_least_fit_offspring_unless_present() {
        let pop = genomes(6);
        let ancestor = genomes(8).pop().unwrap();
        let fitness = [0.0, 3.0, -1.0, 0.5, -2.0, 1.0];
        let cfg = MutationConfig::default();
        let next = next_generation(1, 0, &pop, &fitness, &cfg, Some(&ancestor));
        assert_eq!(next[5], (Origin::Ancestor, ancestor));
        let plain = next_generation(1, 0, &pop, &fitness, &cfg, None);
        assert_eq!(next[..5], plain[..5]);
        // Already there (a survivor): nothing is replaced.
        let next = next_generation(1, 0, &pop, &fitness, &cfg, Some(&pop[1]));
        assert_eq!(next, plain);
    }

    #[test]
    fn statistics_of_a_generation() {
        let fitness = [0.5, -1.0, 3.0, -2.0];
        let outcomes = [game(Winner::Red), game(Winner::Draw), game(Winner::Green)];
        let s = statistics(&fitness, &outcomes);
        assert_eq!((s.best, s.mean, s.poorest), (3.0, 0.125, -2.0));
        assert_eq!((s.wins, s.positive, s.champion), (2, 2, 2));
    }

    #[test]
    fn configs_are_validated_with_the_field_named() {
        assert!(RunConfig::default().validate().is_ok());
        let bad: Result<RunConfig, _> = serde_json::from_str(r#"{"populaton": 4}"#);
        assert!(
            bad.unwrap_err()
                .to_string()
                .contains("unknown field `populaton`")
        );
        let odd = RunConfig {
            population: 5,
            ..RunConfig::default()
        };
        assert!(
            odd.validate()
                .unwrap_err()
                .to_string()
                .starts_with("population:")
        );
        let c: RunConfig = serde_json::from_str(r#"{"game": {"sensor_sectors": 3}}"#).unwrap();
        assert!(
            c.validate()
                .unwrap_err()
                .to_string()
                .starts_with("game.sensor_sectors")
        );
        let c: RunConfig = serde_json::from_str(r#"{"mutation": {"weight_rate": 2}}"#).unwrap();
        assert!(
            c.validate()
                .unwrap_err()
                .to_string()
                .starts_with("mutation.weight_rate")
        );
        let c: RunConfig = serde_json::from_str(r#"{"world": "moon"}"#).unwrap();
        assert!(c.validate().unwrap_err().to_string().starts_with("world:"));
        let c: RunConfig =
            serde_json::from_str(r#"{"world": {"random": 3}, "population": 6}"#).unwrap();
        assert!(c.validate().is_ok());
    }
}
