//! The paper's generational cycle (§IV; `docs/MODEL.md` §4): the
//! tournament, the bimodal fitness (Eq. 6–8, Table 1), ranking,
//! selection and replacement, ancestor elitism and the statistics of
//! Fig. 5.
//!
//! Every random choice of generation `g` comes from RNGs seeded with
//! `derive_seed(derive_seed(run seed, g), stream)` — never from state carried
//! in memory, the clock or the order results arrive in — so a run is a pure
//! function of its configuration.

use crate::config::{FitnessConfig, RunConfig};
use arena::evaluation::Tally;
use arena::{Outcome, Team, Winner, derive_seed};
use neural::{Genome, MutationConfig, mutate, random_genome};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::borrow::Borrow;

/// Random streams of one generation.
#[derive(Clone, Copy)]
enum Stream {
    Initial = 1,
    Opponents = 2,
    GameSeeds = 3,
    Mutation = 4,
    HallOpponents = 5,
    Worlds = 6,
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
/// genome of the stream), so seeding changes only the seeded slots. A
/// population is of genomes, or of anything made from one (a coordinator's
/// shared handles: a seed in many slots is held once).
pub fn initial_population<S: Clone + From<Genome>>(
    config: &RunConfig,
    seeds: &[S],
) -> Result<Vec<S>, neural::GenomeError> {
    let mut rng = rng(config.seed, 0, Stream::Initial);
    let mut population = Vec::with_capacity(config.population);
    for slot in 0..config.population {
        let random = random_genome(config.game.inputs(), 2, &config.init, &mut rng)?;
        population.push(match seeds.get(slot) {
            Some(seed) => seed.clone(),
            None => S::from(random),
        });
    }
    Ok(population)
}

/// Where the controller playing a side of a tournament game sits in its
/// generation: by place, not by identity (`ids::Player` names who plays
/// — a genome or KB — once the places are filled).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Seat {
    /// The member of the population in this slot.
    Member(usize),
    /// The champion in this place of the generation's hall of fame.
    Hall(usize),
}

/// One tournament game. It feeds the fitness of `slot` only (the paper:
/// "`p`'s fitness comes from its own two games"). Games come in reciprocal
/// pairs: leg `2k` with `slot` red, leg `2k + 1` (the same seed and world,
/// colours swapped) with `slot` green, against the `k`-th opponent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PlannedGame {
    pub slot: usize,
    pub leg: u32,
    pub red: Seat,
    pub green: Seat,
    /// Index into the run's training worlds (`world` is 0).
    pub world: usize,
    pub seed: u64,
}

impl PlannedGame {
    /// The side `slot` plays.
    pub fn side(&self) -> Team {
        if self.leg.is_multiple_of(2) {
            Team::Red
        } else {
            Team::Green
        }
    }

    /// The opponent of `slot` in this game.
    pub fn opponent(&self) -> Seat {
        match self.side() {
            Team::Red => self.green,
            Team::Green => self.red,
        }
    }
}

/// Games each individual plays in generation `g` under `config` (once the
/// hall of fame has members).
pub fn games_per_individual(config: &RunConfig, g: u32) -> usize {
    2 * (config.opponents_in(g) + config.hall_opponents()) as usize
}

/// The tournament of generation `g` (`docs/MODEL.md` §4, step 1). Each
/// individual `p` gets `training.opponents` distinct opponents `q ≠ p`
/// drawn uniformly from the population, then `hall_of_fame.opponents`
/// drawn uniformly from the `hall` champions (when there are any), and
/// plays two reciprocal games against each (the same seed and world,
/// colours swapped). With the defaults that is the paper's tournament:
/// one opponent, `2P` games. Games are listed by slot, then leg.
pub fn tournament(config: &RunConfig, generation: u32, hall: usize) -> Vec<PlannedGame> {
    let population = config.population;
    let opponents = config.opponents_in(generation) as usize;
    let hall_opponents = if hall > 0 {
        config.hall_opponents() as usize
    } else {
        0
    };
    let worlds = 1 + config.training.worlds.len();
    let mut draw = rng(config.seed, generation, Stream::Opponents);
    let mut seeds = rng(config.seed, generation, Stream::GameSeeds);
    let mut hall_draw = rng(config.seed, generation, Stream::HallOpponents);
    let mut world_draw = rng(config.seed, generation, Stream::Worlds);
    let mut games = Vec::with_capacity(2 * population * (opponents + hall_opponents));
    if config.training.panel {
        panel_tournament(
            config,
            opponents,
            hall,
            hall_opponents,
            [&mut draw, &mut seeds, &mut hall_draw, &mut world_draw],
            &mut games,
        );
        return games;
    }
    let mut chosen: Vec<usize> = Vec::with_capacity(opponents);
    for p in 0..population {
        // Distinct opponents: rejection among the P − 1 others.
        chosen.clear();
        while chosen.len() < opponents {
            let mut q = draw.random_range(0..population - 1);
            if q >= p {
                q += 1;
            }
            if !chosen.contains(&q) {
                chosen.push(q);
            }
        }
        let hall_chosen: Vec<usize> = (0..hall_opponents)
            .map(|_| hall_draw.random_range(0..hall))
            .collect();
        let all = chosen
            .iter()
            .map(|&q| Seat::Member(q))
            .chain(hall_chosen.into_iter().map(Seat::Hall));
        for (k, opponent) in all.enumerate() {
            // The paper's draws come first and in its order, so the default
            // configuration plays the paper's games.
            let seed = seeds.random::<u64>();
            let world = if worlds > 1 {
                world_draw.random_range(0..worlds)
            } else {
                0
            };
            push_legs(&mut games, p, k, opponent, world, seed);
        }
    }
    games
}

/// The `k`-th pair of `slot`'s games, against `opponent`: leg `2k` with
/// `slot` red, leg `2k + 1` with the colours swapped, in the same world
/// with the same seed.
fn push_legs(
    games: &mut Vec<PlannedGame>,
    slot: usize,
    k: usize,
    opponent: Seat,
    world: usize,
    seed: u64,
) {
    let me = Seat::Member(slot);
    let leg = 2 * k as u32;
    games.push(PlannedGame {
        slot,
        leg,
        red: me,
        green: opponent,
        world,
        seed,
    });
    games.push(PlannedGame {
        slot,
        leg: leg + 1,
        red: opponent,
        green: me,
        world,
        seed,
    });
}

/// The tournament of `training.panel`: one panel for every individual — the
/// same `opponents + 1` members of the population drawn distinct (each
/// individual meets the first `opponents` of them that are not itself),
/// the same hall members, and one seed and world per place of the panel.
fn panel_tournament(
    config: &RunConfig,
    opponents: usize,
    hall: usize,
    hall_opponents: usize,
    [draw, seeds, hall_draw, world_draw]: [&mut ChaCha8Rng; 4],
    games: &mut Vec<PlannedGame>,
) {
    let population = config.population;
    let worlds = 1 + config.training.worlds.len();
    let mut members: Vec<usize> = Vec::with_capacity(opponents + 1);
    while members.len() < (opponents + 1).min(population) {
        let q = draw.random_range(0..population);
        if !members.contains(&q) {
            members.push(q);
        }
    }
    let hall_members: Vec<usize> = (0..hall_opponents)
        .map(|_| hall_draw.random_range(0..hall))
        .collect();
    // A seed and a world for each place: the k-th member place, then the
    // hall places.
    let places = members.len() + hall_members.len();
    let seed_of: Vec<u64> = (0..places).map(|_| seeds.random::<u64>()).collect();
    let world_of: Vec<usize> = (0..places)
        .map(|_| {
            if worlds > 1 {
                world_draw.random_range(0..worlds)
            } else {
                0
            }
        })
        .collect();
    for p in 0..population {
        let mine = members
            .iter()
            .enumerate()
            .filter(|(_, q)| **q != p)
            .take(opponents)
            .map(|(place, &q)| (place, Seat::Member(q)));
        let hall_places = hall_members
            .iter()
            .enumerate()
            .map(|(h, &m)| (members.len() + h, Seat::Hall(m)));
        for (k, (place, opponent)) in mine.chain(hall_places).enumerate() {
            push_legs(games, p, k, opponent, world_of[place], seed_of[place]);
        }
    }
}

/// `F_mode2` (Table 1, as `docs/MODEL.md` §4 reads it) from `p`'s two
/// results of one reciprocal pair.
pub fn mode2(wins: u32, draws: u32, losses: u32) -> f64 {
    match (wins, draws, losses) {
        (2, _, _) => 3.0,
        (1, 1, _) => 1.0,
        (1, _, 1) => 0.5,
        _ => 0.0,
    }
}

/// `F(p) = F_mode2(p) ⊕ F_mode1(p)` (Eq. 6–8) from the two games of one
/// reciprocal pair: `as_red` (`p` red) and `as_green` (`p` green). `big_d`
/// is the world's `D`, `max_ticks` the games' limit (for the speed bonus).
pub fn fitness(
    config: &FitnessConfig,
    big_d: f64,
    max_ticks: u32,
    as_red: &Outcome,
    as_green: &Outcome,
) -> f64 {
    let pair = PairScore::of(config, big_d, max_ticks, as_red, as_green);
    if pair.mode2 > 0.0 {
        pair.mode2
    } else {
        pair.mode1
    }
}

/// One reciprocal pair's two modes.
#[derive(Debug, Clone, Copy, PartialEq)]
struct PairScore {
    mode2: f64,
    mode1: f64,
}

impl PairScore {
    fn of(
        config: &FitnessConfig,
        big_d: f64,
        max_ticks: u32,
        as_red: &Outcome,
        as_green: &Outcome,
    ) -> PairScore {
        let mut tally = Tally::default();
        tally.add(as_red, Team::Red);
        tally.add(as_green, Team::Green);
        let mut mode2 = mode2(tally.wins, tally.draws, tally.losses);
        if config.speed_bonus > 0.0 {
            // The tie-break for capturing sooner (docs/MODEL.md §5).
            for (game, side) in [(as_red, Team::Red), (as_green, Team::Green)] {
                let won = matches!(
                    (game.winner, side),
                    (Winner::Red, Team::Red) | (Winner::Green, Team::Green)
                );
                if won {
                    let early = 1.0 - f64::from(game.ticks) / f64::from(max_ticks.max(1));
                    mode2 += config.speed_bonus * early.clamp(0.0, 1.0);
                }
            }
        }
        // Mode 1 (Eq. 7): d is the best robot's largest distance from its
        // start, averaged over the two games (`docs/MODEL.md` §4).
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
        let mode1 = f_dist - config.stuck_penalty * stuck - config.saturation_penalty * saturated;
        PairScore { mode2, mode1 }
    }
}

/// Fitness of every individual from its games (`planned` and `outcomes`
/// in the same order, as [`tournament`] lists them; `big_d[w]` is `D` of
/// training world `w`). With several pairs per individual, `F_mode2` is
/// the mean of the pairs' Table 1 points and `F_mode1` the mean of their
/// mode-1 values, so ⊕ keeps its meaning (a win anywhere makes fitness
/// positive) and one pair gives exactly Eq. 6.
pub fn population_fitness(
    config: &RunConfig,
    big_d: &[f64],
    planned: &[PlannedGame],
    outcomes: &[Outcome],
) -> Vec<f64> {
    let p = config.population;
    let mut mode2 = vec![0.0; p];
    let mut mode1 = vec![0.0; p];
    let mut pairs = vec![0u32; p];
    for (games, results) in planned.chunks_exact(2).zip(outcomes.chunks_exact(2)) {
        let (a, b) = (&games[0], &games[1]);
        debug_assert!(a.slot == b.slot && a.leg + 1 == b.leg && a.leg % 2 == 0);
        let d = big_d.get(a.world).copied().unwrap_or(big_d[0]);
        let score = PairScore::of(
            &config.fitness,
            d,
            config.tournament_game().max_ticks,
            &results[0],
            &results[1],
        );
        mode2[a.slot] += score.mode2;
        mode1[a.slot] += score.mode1;
        pairs[a.slot] += 1;
    }
    (0..p)
        .map(|s| {
            let n = f64::from(pairs[s].max(1));
            if mode2[s] > 0.0 {
                mode2[s] / n
            } else {
                mode1[s] / n
            }
        })
        .collect()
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
    /// Tournament games won by a member of the population (with the
    /// paper's tournament: every game that ended in a capture).
    pub wins: u32,
    /// Individuals with positive fitness (at `P/2` and above, selection is
    /// purely win/lose based).
    pub positive: u32,
    /// Slot of the fittest individual.
    pub champion: usize,
}

/// The statistics of a generation from its fitness and its games.
pub fn statistics(
    fitness: &[f64],
    planned: &[PlannedGame],
    outcomes: &[Outcome],
) -> GenerationStats {
    let order = rank(fitness);
    let wins = planned
        .iter()
        .zip(outcomes)
        .filter(|(g, o)| match o.winner {
            Winner::Red => matches!(g.red, Seat::Member(_)),
            Winner::Green => matches!(g.green, Seat::Member(_)),
            Winner::Draw => false,
        })
        .count() as u32;
    GenerationStats {
        best: fitness[order[0]],
        mean: fitness.iter().sum::<f64>() / fitness.len() as f64,
        poorest: fitness[order[order.len() - 1]],
        wins,
        positive: fitness.iter().filter(|f| **f > 0.0).count() as u32,
        champion: order[0],
    }
}

/// When a run passes the landmarks of the paper's Fig. 5 (its text: "the
/// highest relative selection value (3 …) is not achieved by any controller
/// before the 50th generation. Early in training, no controller … is able to
/// win any game"; "after the 300th generation … the second purely
/// competitive mode of the fitness function dominates").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Landmarks {
    /// The first generation in which a member of the population won a game.
    pub first_win: Option<u32>,
    /// The first generation whose best fitness is 3 (two wins of a pair).
    pub first_fitness_3: Option<u32>,
    /// The first generation from which at least half the population has
    /// positive fitness for `MODE2_SPAN` generations in a row: from there
    /// on, selection is purely win/lose based.
    pub mode2_from: Option<u32>,
}

/// Generations in a row [`Landmarks::mode2_from`] asks for.
pub const MODE2_SPAN: usize = 10;

impl Landmarks {
    /// The landmarks of a run's statistics, generation 0 first, for a
    /// population of `population`.
    pub fn of(stats: &[GenerationStats], population: usize) -> Landmarks {
        let half = (population / 2) as u32;
        let g = |i: usize| i as u32;
        Landmarks {
            first_win: stats.iter().position(|s| s.wins > 0).map(g),
            first_fitness_3: stats.iter().position(|s| s.best >= 3.0).map(g),
            mode2_from: stats
                .windows(MODE2_SPAN)
                .position(|w| w.iter().all(|s| s.positive >= half))
                .map(g),
        }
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

/// Selection and replacement (`docs/MODEL.md` §4, steps 3–4): the fittest
/// half survive unchanged, in rank order; each produces one mutated
/// offspring, in the same order; the offspring replace the least fit half.
/// Then the `ancestor` (the fittest of generation `g − 2`, when there is
/// one) takes the place of the least fit offspring unless it is already in
/// the new population. Each new member comes with its origin. Members are
/// genomes, or anything holding one: a caller's shared handles make a
/// survivor and the ancestor no copy (a population of a thousand grown
/// genomes is over a hundred megabytes).
pub fn next_generation<G: Borrow<Genome> + Clone + From<Genome>>(
    run_seed: u64,
    generation: u32,
    population: &[G],
    fitness: &[f64],
    mutation: &MutationConfig,
    ancestor: Option<&G>,
) -> Vec<(Origin, G)> {
    let order = rank(fitness);
    let half = population.len() / 2;
    let mut rng = rng(run_seed, generation, Stream::Mutation);
    let mut next: Vec<(Origin, G)> = order[..half]
        .iter()
        .map(|&i| (Origin::Survivor(i), population[i].clone()))
        .collect();
    for &i in &order[..half] {
        next.push((
            Origin::Offspring(i),
            G::from(mutate(population[i].borrow(), mutation, &mut rng)),
        ));
    }
    if let Some(ancestor) = ancestor
        && !next.iter().any(|(_, g)| g.borrow() == ancestor.borrow())
    {
        let last = next.len() - 1;
        next[last] = (Origin::Ancestor, ancestor.clone());
    }
    next
}

/// Whether the champion of generation `g` joins the hall of fame.
pub fn joins_hall(config: &RunConfig, generation: u32) -> bool {
    let h = &config.training.hall_of_fame;
    h.size > 0 && (generation + 1).is_multiple_of(h.every)
}

/// The hall of fame generation `g` plays against: the generations whose
/// champions are in it (the last `size` that joined before `g`, oldest
/// first). Champions join at generations `every · k − 1`.
pub fn hall_generations(config: &RunConfig, generation: u32) -> Vec<u32> {
    let h = &config.training.hall_of_fame;
    if h.size == 0 {
        return Vec::new();
    }
    // Generation every·k − 1 < g  ⇔  k ≤ g / every.
    let newest = generation / h.every;
    let oldest = newest.saturating_sub(h.size as u32 - 1).max(1);
    (oldest..=newest)
        .filter(|&k| k >= 1)
        .map(|k| h.every * k - 1)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{HallOfFameConfig, TrainingConfig};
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
        speed_bonus: 0.0,
    };

    fn config(population: usize, seed: u64) -> RunConfig {
        RunConfig {
            population,
            seed,
            ..RunConfig::default()
        }
    }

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
            assert_eq!(
                fitness(&CFG, 2.5, 1000, &game(a), &game(b)),
                want,
                "{a:?} {b:?}"
            );
        }
        // No win: mode 1 decides (d = 1, D = 2.5).
        for (a, b) in [(Draw, Draw), (Green, Draw), (Green, Red)] {
            assert_eq!(
                fitness(&CFG, 2.5, 1000, &game(a), &game(b)),
                -1.5,
                "{a:?} {b:?}"
            );
        }
        assert_eq!(mode2(0, 2, 0), 0.0);
    }

    #[test]
    fn the_speed_bonus_breaks_ties_inside_mode_2_only() {
        use Winner::*;
        let fast = FitnessConfig {
            speed_bonus: 0.2,
            ..CFG
        };
        let at = |winner, ticks| Outcome {
            ticks,
            ..game(winner)
        };
        // Two wins, at ticks 250 and 500 of 1000: 3 + 0.2 · (0.75 + 0.5).
        let f = fitness(&fast, 2.5, 1000, &at(Red, 250), &at(Green, 500));
        assert!((f - 3.25).abs() < 1e-12, "{f}");
        // A win and a loss stays below a win and a draw however fast.
        let win_loss = fitness(&fast, 2.5, 1000, &at(Red, 1), &at(Red, 1));
        let win_draw = fitness(&fast, 2.5, 1000, &at(Red, 999), &at(Draw, 1000));
        assert!(
            win_loss < 1.0 && win_loss > 0.5 && win_draw < 1.01,
            "{win_loss} {win_draw}"
        );
        assert!(win_loss < win_draw);
        // No win: mode 1, untouched.
        assert_eq!(
            fitness(&fast, 2.5, 1000, &at(Green, 10), &at(Draw, 1000)),
            fitness(&CFG, 2.5, 1000, &at(Green, 10), &at(Draw, 1000))
        );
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
        assert_eq!(fitness(&CFG, 2.5, 1000, &red_game, &green_game), -1.0);
        red_game.red.stuck = true;
        assert_eq!(fitness(&CFG, 2.5, 1000, &red_game, &green_game), -1.5);
        green_game.green.stuck = true;
        assert_eq!(fitness(&CFG, 2.5, 1000, &red_game, &green_game), -2.0);
        green_game.green.saturated = true;
        assert_eq!(fitness(&CFG, 2.5, 1000, &red_game, &green_game), -2.25);
        // Far enough: F_dist = 0, only the penalties remain.
        red_game.red.best_distance = 3.0;
        green_game.green.best_distance = 3.0;
        assert_eq!(fitness(&CFG, 2.5, 1000, &red_game, &green_game), -1.25);
        // ⊕: a win (and here a draw) discards every mode-1 penalty.
        red_game.winner = Winner::Red;
        assert_eq!(fitness(&CFG, 2.5, 1000, &red_game, &green_game), 1.0);
    }

    #[test]
    fn ranking_breaks_ties_by_slot() {
        assert_eq!(rank(&[1.0, 3.0, 1.0, -2.0, 3.0]), vec![1, 4, 0, 2, 3]);
    }

    /// The paper's tournament as the first release drew it: per individual,
    /// one opponent from the opponents stream, then one seed from the seeds
    /// stream. Runs stored by that release must plan the same games.
    fn first_release_tournament(
        run_seed: u64,
        g: u32,
        population: usize,
    ) -> Vec<(usize, usize, u64)> {
        let mut opponents = rng(run_seed, g, Stream::Opponents);
        let mut seeds = rng(run_seed, g, Stream::GameSeeds);
        (0..population)
            .map(|p| {
                let mut q = opponents.random_range(0..population - 1);
                if q >= p {
                    q += 1;
                }
                (p, q, seeds.random::<u64>())
            })
            .collect()
    }

    #[test]
    fn the_default_tournament_is_the_papers() {
        for seed in 0..20 {
            let games = tournament(&config(6, seed), 3, 0);
            assert_eq!(games.len(), 12);
            let old = first_release_tournament(seed, 3, 6);
            for (pair, (p, q, s)) in games.chunks(2).zip(old) {
                let (a, b) = (pair[0], pair[1]);
                assert_eq!((a.slot, a.leg, b.slot, b.leg), (p, 0, p, 1));
                assert_eq!((a.red, a.green), (Seat::Member(p), Seat::Member(q)));
                assert_eq!((a.red, a.green), (b.green, b.red), "reciprocal");
                assert_eq!((a.seed, b.seed), (s, s), "same places");
                assert_eq!((a.world, b.world), (0, 0));
                assert_ne!(p, q);
            }
            assert_eq!(
                games,
                tournament(&config(6, seed), 3, 0),
                "a function of (seed, g)"
            );
        }
        assert_ne!(
            tournament(&config(20, 1), 3, 0),
            tournament(&config(20, 1), 4, 0)
        );
    }

    #[test]
    fn several_opponents_from_the_population_the_hall_and_the_worlds() {
        let mut c = config(8, 5);
        c.training = TrainingConfig {
            opponents: 3,
            hall_of_fame: HallOfFameConfig {
                size: 4,
                every: 1,
                opponents: 2,
            },
            worlds: vec![
                arena::WorldSpec::Named("open".into()),
                arena::WorldSpec::Random { random: 3 },
            ],
            panel: false,
            final_opponents: 0,
            max_ticks: 0,
        };
        assert_eq!(games_per_individual(&c, 7), 10);
        let games = tournament(&c, 7, 3);
        assert_eq!(games.len(), 8 * 10);
        let mut worlds_seen = [false; 3];
        for (p, mine) in games.chunks(10).enumerate() {
            let opponents: Vec<Seat> = mine.iter().step_by(2).map(|g| g.opponent()).collect();
            let members: Vec<usize> = opponents
                .iter()
                .filter_map(|o| match o {
                    Seat::Member(q) => Some(*q),
                    Seat::Hall(_) => None,
                })
                .collect();
            assert_eq!(members.len(), 3);
            assert!(members.iter().all(|&q| q != p && q < 8));
            let mut distinct = members.clone();
            distinct.sort();
            distinct.dedup();
            assert_eq!(distinct.len(), 3, "distinct opponents");
            assert!(
                opponents[3..]
                    .iter()
                    .all(|o| matches!(o, Seat::Hall(h) if *h < 3))
            );
            for (k, pair) in mine.chunks(2).enumerate() {
                assert_eq!(pair[0].slot, p);
                assert_eq!((pair[0].leg, pair[1].leg), (2 * k as u32, 2 * k as u32 + 1));
                assert_eq!(pair[0].red, Seat::Member(p));
                assert_eq!(pair[1].green, Seat::Member(p));
                assert_eq!(pair[0].side(), Team::Red);
                assert_eq!(pair[1].side(), Team::Green);
                assert_eq!((pair[0].seed, pair[0].world), (pair[1].seed, pair[1].world));
                worlds_seen[pair[0].world] = true;
            }
        }
        assert_eq!(worlds_seen, [true; 3]);
        // An empty hall: only the population's opponents.
        assert_eq!(tournament(&c, 0, 0).len(), 8 * 6);
        // The first pair of each individual does not depend on the hall.
        let without = tournament(&c, 7, 0);
        for p in 0..8 {
            assert_eq!(games[10 * p].red, without[6 * p].red);
            assert_eq!(games[10 * p].green, without[6 * p].green);
        }
    }

    #[test]
    fn the_last_generation_can_meet_more_opponents() {
        let mut c = config(10, 3);
        c.generations = 20;
        c.training.opponents = 2;
        c.training.final_opponents = 8;
        assert_eq!(tournament(&c, 18, 0).len(), 10 * 4);
        let last = tournament(&c, 19, 0);
        assert_eq!(last.len(), 10 * 16);
        assert_eq!(games_per_individual(&c, 19), 16);
        for (p, mine) in last.chunks(16).enumerate() {
            let mut met: Vec<Seat> = mine.iter().step_by(2).map(|g| g.opponent()).collect();
            met.sort_by_key(|o| match o {
                Seat::Member(q) | Seat::Hall(q) => *q,
            });
            met.dedup();
            assert_eq!(met.len(), 8, "distinct");
            assert!(!met.contains(&Seat::Member(p)));
        }
        // Off: every generation alike, the first draws unchanged.
        c.training.final_opponents = 0;
        assert_eq!(tournament(&c, 19, 0).len(), 10 * 4);
        c.training.final_opponents = 8;
        c.training.panel = true;
        assert_eq!(tournament(&c, 19, 0).len(), 10 * 16);
    }

    #[test]
    fn a_panel_gives_every_individual_the_same_games() {
        let mut c = config(8, 5);
        c.training.opponents = 3;
        c.training.panel = true;
        c.training.hall_of_fame = HallOfFameConfig {
            size: 4,
            every: 1,
            opponents: 2,
        };
        c.training.worlds = vec![arena::WorldSpec::Named("open".into())];
        let games = tournament(&c, 7, 3);
        assert_eq!(games.len(), 8 * 10);
        // The panel: the opponents every individual meets, with their seeds
        // and worlds; a member meets the panel's others and one more.
        let mut panel = std::collections::HashMap::new();
        for (p, mine) in games.chunks(10).enumerate() {
            let opponents: Vec<(Seat, u64, usize)> = mine
                .iter()
                .step_by(2)
                .map(|g| (g.opponent(), g.seed, g.world))
                .collect();
            assert!(opponents.iter().all(|(o, _, _)| *o != Seat::Member(p)));
            for (o, seed, world) in &opponents {
                assert_eq!(
                    *panel.entry(*o).or_insert((*seed, *world)),
                    (*seed, *world),
                    "{o:?}: the same seed and world for everyone"
                );
            }
            let members = opponents
                .iter()
                .filter(|(o, _, _)| matches!(o, Seat::Member(_)))
                .count();
            assert_eq!(members, 3);
            for pair in mine.chunks(2) {
                assert_eq!(
                    (pair[0].red, pair[1].green),
                    (Seat::Member(p), Seat::Member(p))
                );
                assert_eq!(pair[0].seed, pair[1].seed);
            }
        }
        let members = panel
            .keys()
            .filter(|o| matches!(o, Seat::Member(_)))
            .count();
        assert_eq!(members, 4, "three opponents and one in a member's place");
        assert_eq!(games, tournament(&c, 7, 3), "a function of (seed, g)");
        // Without it, the paper's draws.
        c.training.panel = false;
        assert_ne!(games, tournament(&c, 7, 3));
    }

    #[test]
    fn fitness_over_several_pairs_keeps_the_exclusive_or() {
        use Winner::*;
        let mut c = config(2, 1);
        c.fitness = CFG;
        c.training.opponents = 1;
        let plan = |pairs: usize| -> Vec<PlannedGame> {
            (0..2)
                .flat_map(|slot| {
                    (0..2 * pairs).map(move |leg| PlannedGame {
                        slot,
                        leg: leg as u32,
                        red: Seat::Member(if leg % 2 == 0 { slot } else { 1 - slot }),
                        green: Seat::Member(if leg % 2 == 0 { 1 - slot } else { slot }),
                        world: 0,
                        seed: 0,
                    })
                })
                .collect()
        };
        // One pair: exactly Eq. 6.
        let one = [game(Red), game(Green), game(Draw), game(Draw)];
        assert_eq!(
            population_fitness(&c, &[2.5], &plan(1), &one),
            vec![
                fitness(&CFG, 2.5, 1000, &one[0], &one[1]),
                fitness(&CFG, 2.5, 1000, &one[2], &one[3])
            ]
        );
        // Two pairs: slot 0 wins twice then nothing (mode 2: (3 + 0) / 2);
        // slot 1 never wins (mode 1: the mean of its pairs, −1.5 each).
        let two = [
            game(Red),
            game(Green),
            game(Draw),
            game(Draw),
            game(Draw),
            game(Red),
            game(Draw),
            game(Draw),
        ];
        assert_eq!(
            population_fitness(&c, &[2.5], &plan(2), &two),
            vec![1.5, -1.5]
        );
    }

    #[test]
    fn statistics_count_the_populations_wins_only() {
        let planned = [
            PlannedGame {
                slot: 0,
                leg: 0,
                red: Seat::Member(0),
                green: Seat::Hall(0),
                world: 0,
                seed: 1,
            },
            PlannedGame {
                slot: 0,
                leg: 1,
                red: Seat::Hall(0),
                green: Seat::Member(0),
                world: 0,
                seed: 1,
            },
            PlannedGame {
                slot: 1,
                leg: 0,
                red: Seat::Member(1),
                green: Seat::Member(0),
                world: 0,
                seed: 2,
            },
        ];
        let outcomes = [game(Winner::Red), game(Winner::Red), game(Winner::Green)];
        let fitness = [0.5, -1.0, 3.0, -2.0];
        let s = statistics(&fitness, &planned, &outcomes);
        assert_eq!((s.best, s.mean, s.poorest), (3.0, 0.125, -2.0));
        // The hall member's win (second game) is not the population's.
        assert_eq!((s.wins, s.positive, s.champion), (2, 2, 2));
    }

    #[test]
    fn the_hall_keeps_the_last_champions() {
        let mut c = config(4, 1);
        assert!(hall_generations(&c, 10).is_empty());
        c.training.hall_of_fame = HallOfFameConfig {
            size: 3,
            every: 5,
            opponents: 1,
        };
        assert_eq!(hall_generations(&c, 0), Vec::<u32>::new());
        assert_eq!(hall_generations(&c, 4), Vec::<u32>::new());
        assert_eq!(hall_generations(&c, 5), vec![4]);
        assert_eq!(hall_generations(&c, 12), vec![4, 9]);
        assert_eq!(hall_generations(&c, 30), vec![19, 24, 29]);
        for g in 0..40 {
            let joined: Vec<u32> = (0..g).filter(|&h| joins_hall(&c, h)).collect();
            let want = joined[joined.len().saturating_sub(3)..].to_vec();
            assert_eq!(hall_generations(&c, g), want, "generation {g}");
        }
    }

    fn genomes(n: usize) -> Vec<Genome> {
        initial_population(&config(n, 1), &[]).unwrap()
    }

    #[test]
    fn landmarks_of_fig_5() {
        let stat = |best: f64, wins: u32, positive: u32| GenerationStats {
            best,
            mean: 0.0,
            poorest: 0.0,
            wins,
            positive,
            champion: 0,
        };
        let mut stats = vec![stat(-1.0, 0, 0), stat(0.5, 2, 3), stat(3.0, 4, 10)];
        // Half of 20 positive in generations 2 and 3, not in 4, then from
        // generation 5 on for 10 generations.
        stats.push(stat(3.0, 9, 10));
        stats.push(stat(3.0, 9, 9));
        stats.extend((0..10).map(|_| stat(3.0, 12, 11)));
        let l = Landmarks::of(&stats, 20);
        assert_eq!(
            l,
            Landmarks {
                first_win: Some(1),
                first_fitness_3: Some(2),
                mode2_from: Some(5)
            }
        );
        let none = Landmarks::of(&stats[..1], 20);
        assert_eq!(
            (none.first_win, none.first_fitness_3, none.mode2_from),
            (None, None, None)
        );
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
    fn survivors_and_the_ancestor_are_the_callers_handles_not_copies() {
        let pop: Vec<std::sync::Arc<Genome>> =
            genomes(6).into_iter().map(std::sync::Arc::new).collect();
        let ancestor = std::sync::Arc::new(genomes(8).pop().unwrap());
        let fitness = [0.0, 3.0, -1.0, 0.5, -2.0, 1.0];
        let cfg = MutationConfig::default();
        let next = next_generation(1, 0, &pop, &fitness, &cfg, Some(&ancestor));
        for (origin, member) in &next {
            match origin {
                Origin::Survivor(i) => assert!(std::sync::Arc::ptr_eq(member, &pop[*i])),
                Origin::Ancestor => assert!(std::sync::Arc::ptr_eq(member, &ancestor)),
                Origin::Offspring(i) => assert!(!std::sync::Arc::ptr_eq(member, &pop[*i])),
            }
        }
        // The same generation as of plain genomes.
        let plain = next_generation(1, 0, &genomes(6), &fitness, &cfg, Some(&*ancestor));
        assert!(
            next.iter()
                .zip(&plain)
                .all(|((o, a), (p, b))| o == p && **a == *b)
        );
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
}
