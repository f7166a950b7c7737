//! A whole run in this process: the same cycle the coordinator drives,
//! with the games played by the `arena` directly on a few threads. Given
//! the same configuration it produces exactly the generations and the
//! champion the service does (the games are pure functions, the cycle is
//! the same code and the results are matched to games by position).

use crate::config::{ConfigError, RunConfig};
use crate::cycle::{self, GenerationStats, PlannedGame, Seat};
use crate::exhibition::{self, ExhibitionKind, Side};
use crate::genome_hash;
use arena::evaluation::Tally;
use arena::{Arena, Controller, Outcome};
use ids::GenomeId;
use neural::{Genome, Network};
use serde::Serialize;
use std::collections::VecDeque;
use std::sync::atomic::{AtomicUsize, Ordering};

#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error("initial population: {0}")]
    Genome(#[from] neural::GenomeError),
    #[error("seed_genomes[{index}]: {reason}")]
    Seed { index: usize, reason: String },
    #[error("generation {generation}: {source}")]
    Game {
        generation: u32,
        source: arena::GameError,
    },
}

/// A genome of a population with its content hash.
#[derive(Debug, Clone, PartialEq)]
pub struct Member {
    pub hash: GenomeId,
    pub genome: Genome,
}

impl std::borrow::Borrow<Genome> for Member {
    fn borrow(&self) -> &Genome {
        &self.genome
    }
}

impl From<Genome> for Member {
    fn from(genome: Genome) -> Member {
        Member::new(genome)
    }
}

impl Member {
    pub fn new(genome: Genome) -> Member {
        Member {
            hash: genome_hash(&genome),
            genome,
        }
    }
}

/// What one generation left behind.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GenerationRecord {
    pub generation: u32,
    #[serde(flatten)]
    pub stats: GenerationStats,
    /// Fitness by slot.
    pub fitness: Vec<f64>,
    /// The champion's genome id (the fittest individual).
    pub champion_id: GenomeId,
    /// The champion against KB, when this generation measured it.
    pub absolute: Option<Tally>,
}

/// A run in progress, in memory.
#[derive(Debug)]
pub struct Run {
    config: RunConfig,
    /// The training worlds, each ready for its games.
    worlds: Vec<Arena>,
    big_d: Vec<f64>,
    generation: u32,
    population: Vec<Member>,
    ancestor: Option<Member>,
    /// Champions that joined the hall of fame, with their generation.
    hall: VecDeque<(u32, Member)>,
    history: Vec<GenerationRecord>,
}

impl Run {
    /// Starts a run: validates the configuration and draws generation 0
    /// (the `seeds` take the first slots, as `seed_genomes` do).
    pub fn new(config: RunConfig, seeds: &[Genome]) -> Result<Run, RunError> {
        let worlds = config.validate()?;
        for (index, g) in seeds.iter().enumerate() {
            if g.inputs() != config.game.inputs() || g.outputs().len() != 2 {
                return Err(RunError::Seed {
                    index,
                    reason: format!(
                        "the genome has {} inputs and {} outputs; this run's controllers need {} and 2",
                        g.inputs(),
                        g.outputs().len(),
                        config.game.inputs()
                    ),
                });
            }
        }
        let population = cycle::initial_population(&config, seeds)?
            .into_iter()
            .map(Member::new)
            .collect();
        let big_d = worlds
            .iter()
            .map(|w| f64::from(w.minimal_competence_distance()))
            .collect();
        let worlds = worlds.into_iter().map(Arena::new).collect();
        Ok(Run {
            config,
            worlds,
            big_d,
            generation: 0,
            population,
            ancestor: None,
            hall: VecDeque::new(),
            history: Vec::new(),
        })
    }

    pub fn config(&self) -> &RunConfig {
        &self.config
    }

    /// Generations played so far.
    pub fn generations_done(&self) -> u32 {
        self.generation
    }

    pub fn finished(&self) -> bool {
        self.generation >= self.config.generations
    }

    /// The current population (the last one, once finished).
    pub fn population(&self) -> &[Member] {
        &self.population
    }

    pub fn history(&self) -> &[GenerationRecord] {
        &self.history
    }

    /// Plays the current generation on `threads` threads, closes it and
    /// breeds the next. Returns its record, or `None` when the run is
    /// finished already.
    pub fn step(&mut self, threads: usize) -> Result<Option<&GenerationRecord>, RunError> {
        if self.finished() {
            return Ok(None);
        }
        let g = self.generation;
        let hall_members: Vec<&Member> = self.hall.iter().map(|(_, m)| m).collect();
        let planned = cycle::tournament(&self.config, g, hall_members.len());
        let networks: Vec<Network> = self
            .population
            .iter()
            .map(|m| Network::new(&m.genome))
            .collect();
        let hall_networks: Vec<Network> = hall_members
            .iter()
            .map(|m| Network::new(&m.genome))
            .collect();
        let controller = |p: Seat| match p {
            Seat::Member(s) => Controller::Network(&networks[s]),
            Seat::Hall(h) => Controller::Network(&hall_networks[h]),
        };
        let config = &self.config;
        let worlds = &self.worlds;
        let tournament_game = config.tournament_game();
        let outcomes = par_map(&planned, threads, |game: &PlannedGame| {
            worlds[game.world].play(
                &tournament_game,
                controller(game.red),
                controller(game.green),
                game.seed,
            )
        })
        .into_iter()
        .collect::<Result<Vec<Outcome>, _>>()
        .map_err(|source| RunError::Game {
            generation: g,
            source,
        })?;

        let fitness = cycle::population_fitness(config, &self.big_d, &planned, &outcomes);
        let stats = cycle::statistics(&fitness, &planned, &outcomes);

        // The champion against KB, when this generation measures it.
        let absolute = if exhibition::measures_absolute(config, g) {
            // Replays are not played here, so whether the champion changed
            // does not matter.
            let games: Vec<_> = exhibition::exhibitions(config, g, stats.champion, false, &planned)
                .into_iter()
                .filter(|e| e.kind == ExhibitionKind::Absolute)
                .collect();
            let side_controller = |s: Side| match s {
                Side::Seat(p) => controller(p),
                Side::Kb => Controller::KnowledgeBased,
            };
            let results = par_map(&games, threads, |e| {
                worlds[e.world]
                    .play(
                        &config.game,
                        side_controller(e.red),
                        side_controller(e.green),
                        e.seed,
                    )
                    .map(|o| (e.side, o))
            });
            let mut tally = Tally::default();
            for r in results {
                let (side, o) = r.map_err(|source| RunError::Game {
                    generation: g,
                    source,
                })?;
                tally.add(&o, side);
            }
            Some(tally)
        } else {
            None
        };
        drop(networks);
        drop(hall_networks);

        let champion = self.population[stats.champion].clone();
        if g + 1 < self.config.generations {
            let population = cycle::next_generation(
                self.config.seed,
                g,
                &self.population,
                &fitness,
                &self.config.mutation,
                self.ancestor.as_ref(),
            )
            .into_iter()
            .map(|(_, member)| member)
            .collect();
            self.population = population;
            self.ancestor = Some(champion.clone());
        }
        if cycle::joins_hall(&self.config, g) {
            self.hall.push_back((g, champion.clone()));
            while self.hall.len() > self.config.training.hall_of_fame.size {
                self.hall.pop_front();
            }
        }
        self.history.push(GenerationRecord {
            generation: g,
            stats,
            fitness,
            champion_id: champion.hash,
            absolute,
        });
        self.generation += 1;
        Ok(self.history.last())
    }

    /// Plays every generation left.
    pub fn run_to_end(&mut self, threads: usize) -> Result<(), RunError> {
        while self.step(threads)?.is_some() {}
        Ok(())
    }

    /// The champion of the newest generation played (the fittest), the
    /// run's champion once it is finished. `None` before the first
    /// generation is played.
    pub fn champion(&self) -> Option<&Member> {
        let last = self.history.last()?;
        // Once a generation is bred the champion's old population is gone;
        // it lives on as the ancestor (and usually as a survivor).
        self.population
            .iter()
            .chain(self.ancestor.iter())
            .find(|m| m.hash == last.champion_id)
    }
}

/// `f` over `items` on `threads` threads (at least one), results in the
/// order of `items` whatever order they finish in.
pub fn par_map<T: Sync, R: Send>(
    items: &[T],
    threads: usize,
    f: impl Fn(&T) -> R + Sync,
) -> Vec<R> {
    let threads = threads.clamp(1, items.len().max(1));
    if threads == 1 {
        return items.iter().map(f).collect();
    }
    let next = AtomicUsize::new(0);
    let mut parts: Vec<Vec<(usize, R)>> = std::thread::scope(|scope| {
        let workers: Vec<_> = (0..threads)
            .map(|_| {
                scope.spawn(|| {
                    let mut out = Vec::new();
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        let Some(item) = items.get(i) else { break };
                        out.push((i, f(item)));
                    }
                    out
                })
            })
            .collect();
        workers
            .into_iter()
            .map(|w| w.join().unwrap_or_else(|e| std::panic::resume_unwind(e)))
            .collect()
    });
    let mut all: Vec<(usize, R)> = parts.drain(..).flatten().collect();
    all.sort_by_key(|(i, _)| *i);
    all.into_iter().map(|(_, r)| r).collect()
}
