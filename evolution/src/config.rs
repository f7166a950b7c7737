//! A run's configuration: the paper's experiment by default, and the
//! training options of `docs/MODEL.md` §5 (each off by default).

use arena::{GameConfig, World, WorldSpec};
use neural::{InitConfig, MutationConfig};
use serde::{Deserialize, Serialize};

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
    /// Beyond the paper (0 = off, the default): a tie-break inside mode 2
    /// for capturing sooner. Each win of a pair adds `speed_bonus · (1 −
    /// ticks / max_ticks)` to the pair's Table 1 points. At most
    /// `MAX_SPEED_BONUS`, so the table's order of results is kept.
    pub speed_bonus: f64,
}

impl Default for FitnessConfig {
    fn default() -> Self {
        FitnessConfig {
            alpha: 1.0,
            stuck_penalty: 1.0,
            saturation_penalty: 1.0,
            speed_bonus: 0.0,
        }
    }
}

/// Absolute fitness against the knowledge-based controller (docs/MODEL.md §4): a
/// measurement only, it never feeds selection.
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

/// Past champions kept as opponents (competitive coevolution's hall of
/// fame, Rosin & Belew 1997). Off when `size` is 0.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HallOfFameConfig {
    /// Champions kept, the most recent ones (0 = no hall of fame). Default 0.
    pub size: usize,
    /// Every this many generations the champion joins the hall. Default 1.
    pub every: u32,
    /// Hall members each individual plays per generation, two reciprocal
    /// games each, drawn uniformly from the hall. Default 1.
    pub opponents: u32,
}

impl Default for HallOfFameConfig {
    fn default() -> Self {
        HallOfFameConfig {
            size: 0,
            every: 1,
            opponents: 1,
        }
    }
}

/// Training options beyond the paper's cycle. Each is off by default, so a
/// configuration without them is the paper's experiment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainingConfig {
    /// Opponents drawn from the population for each individual per
    /// generation (distinct, never itself), two reciprocal games each.
    /// Default 1 (the paper's).
    pub opponents: u32,
    /// Past champions as further opponents.
    pub hall_of_fame: HallOfFameConfig,
    /// Further training worlds beside `world`: each pair of reciprocal
    /// games is played in a world drawn uniformly from `world` and these.
    /// Default none.
    pub worlds: Vec<WorldSpec>,
    /// Every individual meets the same panel each generation: the same
    /// `opponents` members of the population (a panel member meets one
    /// more member in its own place), the same hall members, each on the
    /// same seed and in the same world — so individuals are ranked on the
    /// same games (common random numbers). Default false.
    pub panel: bool,
    /// Opponents from the population in the last generation instead of
    /// `opponents` (0, the default: `opponents`): a last tournament of many
    /// more games, so that the champion — the fittest of the last
    /// generation — is chosen on a long record rather than on a few lucky
    /// games.
    pub final_opponents: u32,
    /// Ticks before a tournament game is a draw: shorter training games
    /// than the games that measure (the absolute fitness against KB keeps
    /// `game.max_ticks`). 0, the default, is `game.max_ticks`.
    pub max_ticks: u32,
}

impl Default for TrainingConfig {
    fn default() -> Self {
        TrainingConfig {
            opponents: 1,
            hall_of_fame: HallOfFameConfig::default(),
            worlds: Vec::new(),
            panel: false,
            final_opponents: 0,
            max_ticks: 0,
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
    /// Left out of a document: the default game on
    /// [`arena::Engine::FOR_NEW_RUNS`], as a `game` table that names no
    /// engine reads.
    #[serde(default = "GameConfig::for_new_runs")]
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
    /// Record the champion's two games as replays (for the dashboard).
    /// Default true.
    pub replays: bool,
    /// With `replays`, which generations record them: the first, the last
    /// and every `replays_every`-th (1: every generation). Default 20: a
    /// replay is about 17 KB compressed, most of what a generation would
    /// store (docs/BENCHMARKS.md, storage).
    pub replays_every: u32,
    /// With `replays`, also record every generation whose champion is not
    /// the previous generation's. Default false.
    pub replays_on_change: bool,
    /// Training options beyond the paper's cycle (all off by default).
    pub training: TrainingConfig,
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
            replays_every: 20,
            replays_on_change: false,
            training: TrainingConfig::default(),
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

pub(crate) fn config_error(field: impl Into<String>, reason: impl Into<String>) -> ConfigError {
    ConfigError {
        field: field.into(),
        reason: reason.into(),
    }
}

/// Most training worlds a run may name (`world` included).
pub const MAX_WORLDS: usize = 64;

/// The bounds [`RunConfig::validate`] checks that are not named above (the
/// API's document states the same ones).
pub mod limits {
    use std::ops::RangeInclusive;
    /// Characters of a run's name.
    pub const NAME_LENGTH: RangeInclusive<usize> = 1..=200;
    /// Members of the population (an even number).
    pub const POPULATION: RangeInclusive<usize> = 2..=1000;
    pub const GENERATIONS: RangeInclusive<u32> = 1..=1_000_000;
    pub const REPLAYS_EVERY: RangeInclusive<u32> = 1..=1_000_000;
    /// Each of the fitness weights (α and the two penalties).
    pub const FITNESS_WEIGHT: RangeInclusive<f64> = 0.0..=1000.0;
    /// Games of one absolute-fitness measurement.
    pub const ABSOLUTE_GAMES: RangeInclusive<u32> = 0..=10_000;
}
/// The largest `fitness.speed_bonus`: two fast wins add less than 0.5, the
/// smallest step of Table 1 (a win and a loss, 0.5, stays below a win and a
/// draw, 1).
pub const MAX_SPEED_BONUS: f64 = 0.2;
/// Most opponents per individual per generation (population and hall).
pub const MAX_OPPONENTS: u32 = 64;
/// Most champions a hall of fame keeps.
pub const MAX_HALL: usize = 1000;

impl RunConfig {
    /// Checks every field; every world must exist and have room for the
    /// game. Returns the training worlds, `world` first.
    pub fn validate(&self) -> Result<Vec<World>, ConfigError> {
        use limits::*;
        if self.name.trim().is_empty() || !NAME_LENGTH.contains(&self.name.len()) {
            return Err(config_error(
                "name",
                format!(
                    "must be {} to {} characters",
                    NAME_LENGTH.start(),
                    NAME_LENGTH.end()
                ),
            ));
        }
        if !POPULATION.contains(&self.population) || !self.population.is_multiple_of(2) {
            return Err(config_error(
                "population",
                format!(
                    "must be an even number within {POPULATION:?}, found {}",
                    self.population
                ),
            ));
        }
        if !GENERATIONS.contains(&self.generations) {
            return Err(config_error(
                "generations",
                format!("must be within {GENERATIONS:?}, found {}", self.generations),
            ));
        }
        if !REPLAYS_EVERY.contains(&self.replays_every) {
            return Err(config_error(
                "replays_every",
                format!(
                    "must be within {REPLAYS_EVERY:?}, found {}",
                    self.replays_every
                ),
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
            if !FITNESS_WEIGHT.contains(&v) {
                return Err(config_error(
                    field,
                    format!(
                        "must be within {}..={}, found {v}",
                        FITNESS_WEIGHT.start(),
                        FITNESS_WEIGHT.end()
                    ),
                ));
            }
        }
        if !(0.0..=MAX_SPEED_BONUS).contains(&self.fitness.speed_bonus) {
            return Err(config_error(
                "fitness.speed_bonus",
                format!(
                    "must be within 0..={MAX_SPEED_BONUS}, found {}",
                    self.fitness.speed_bonus
                ),
            ));
        }
        self.mutation
            .validate()
            .map_err(|e| config_error(format!("mutation.{}", e.field), e.reason))?;
        self.init
            .validate()
            .map_err(|e| config_error(format!("init.{}", e.field), e.reason))?;
        if !ABSOLUTE_GAMES.contains(&self.absolute_fitness.games) {
            return Err(config_error(
                "absolute_fitness.games",
                format!(
                    "must be at most {}, found {}",
                    ABSOLUTE_GAMES.end(),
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
        self.validate_training()?;
        let mut worlds = Vec::with_capacity(1 + self.training.worlds.len());
        for (field, spec) in std::iter::once(("world".to_string(), &self.world)).chain(
            self.training
                .worlds
                .iter()
                .enumerate()
                .map(|(i, w)| (format!("training.worlds[{i}]"), w)),
        ) {
            let world = World::from_spec(spec).map_err(|e| config_error(&field, e.to_string()))?;
            arena::Placement::draw(&world, &self.game, self.seed)
                .map_err(|e| config_error(&field, e.to_string()))?;
            worlds.push(world);
        }
        Ok(worlds)
    }

    fn validate_training(&self) -> Result<(), ConfigError> {
        let t = &self.training;
        // With a panel, a panel member meets one member more in its place.
        let most = (self.population - 1 - usize::from(t.panel)).min(MAX_OPPONENTS as usize);
        if t.opponents == 0 || t.opponents as usize > most {
            return Err(config_error(
                "training.opponents",
                format!(
                    "must be within 1..={most} (distinct members other than oneself, at most {MAX_OPPONENTS}), found {}",
                    t.opponents
                ),
            ));
        }
        if t.final_opponents as usize > most {
            return Err(config_error(
                "training.final_opponents",
                format!(
                    "must be within 0..={most} (0: as training.opponents), found {}",
                    t.final_opponents
                ),
            ));
        }
        let h = &t.hall_of_fame;
        if h.size > MAX_HALL {
            return Err(config_error(
                "training.hall_of_fame.size",
                format!("must be within 0..={MAX_HALL}, found {}", h.size),
            ));
        }
        if h.every == 0 {
            return Err(config_error(
                "training.hall_of_fame.every",
                "must be at least 1, found 0",
            ));
        }
        if h.opponents == 0 || h.opponents > MAX_OPPONENTS {
            return Err(config_error(
                "training.hall_of_fame.opponents",
                format!("must be within 1..={MAX_OPPONENTS}, found {}", h.opponents),
            ));
        }
        if t.max_ticks > self.game.max_ticks {
            return Err(config_error(
                "training.max_ticks",
                format!(
                    "must be within 0..={} (game.max_ticks; 0 is game.max_ticks), found {}",
                    self.game.max_ticks, t.max_ticks
                ),
            ));
        }
        if t.worlds.len() + 1 > MAX_WORLDS {
            return Err(config_error(
                "training.worlds",
                format!(
                    "at most {} worlds beside `world`, found {}",
                    MAX_WORLDS - 1,
                    t.worlds.len()
                ),
            ));
        }
        Ok(())
    }

    /// Training world `index`: 0 is `world`, `i` is `training.worlds[i - 1]`.
    pub fn world_spec(&self, index: usize) -> Option<&WorldSpec> {
        match index {
            0 => Some(&self.world),
            i => self.training.worlds.get(i - 1),
        }
    }

    /// The training options in effect, as (option, what it does) lines for
    /// people (the run page): empty for the paper's cycle.
    pub fn training_summary(&self) -> Vec<(String, String)> {
        let t = &self.training;
        let mut lines = Vec::new();
        if t.opponents != 1 {
            lines.push((
                "training.opponents".into(),
                format!(
                    "{} opponents from the population per individual and generation, two reciprocal games each",
                    t.opponents
                ),
            ));
        }
        let h = &t.hall_of_fame;
        if h.size > 0 {
            lines.push((
                "training.hall_of_fame".into(),
                format!(
                    "the last {} champions (one every {} generations) as opponents; {} of them per individual, two reciprocal games each",
                    h.size, h.every, h.opponents
                ),
            ));
        }
        if t.final_opponents != 0 {
            lines.push((
                "training.final_opponents".into(),
                format!(
                    "in the last generation {} opponents from the population per individual, so that the champion is chosen on a long record",
                    t.final_opponents
                ),
            ));
        }
        if t.max_ticks != 0 {
            lines.push((
                "training.max_ticks".into(),
                format!(
                    "tournament games last at most {} ticks (games against KB {})",
                    t.max_ticks, self.game.max_ticks
                ),
            ));
        }
        if t.panel {
            lines.push((
                "training.panel".into(),
                "every individual meets the same opponents on the same seeds and worlds each generation".into(),
            ));
        }
        if !t.worlds.is_empty() {
            let names: Vec<String> = std::iter::once(&self.world)
                .chain(&t.worlds)
                .map(world_name)
                .collect();
            lines.push((
                "training.worlds".into(),
                format!(
                    "each pair of games in one of {} worlds: {}",
                    names.len(),
                    names.join(", ")
                ),
            ));
        }
        lines
    }

    /// Where this configuration and `other` differ, filled in (every field
    /// with its value, defaults written out): each differing value's dotted
    /// path with both values as JSON, `(path, mine, other)`, sorted by path.
    pub fn differences(&self, other: &RunConfig) -> Vec<(String, String, String)> {
        fn walk(
            path: &str,
            a: &serde_json::Value,
            b: &serde_json::Value,
            out: &mut Vec<(String, String, String)>,
        ) {
            match (a, b) {
                (serde_json::Value::Object(x), serde_json::Value::Object(y)) => {
                    for (k, v) in x {
                        let p = if path.is_empty() {
                            k.clone()
                        } else {
                            format!("{path}.{k}")
                        };
                        walk(&p, v, y.get(k).unwrap_or(&serde_json::Value::Null), out);
                    }
                }
                _ if a != b => out.push((path.to_string(), a.to_string(), b.to_string())),
                _ => {}
            }
        }
        let mut out = Vec::new();
        // A configuration always serialises (plain data, string keys).
        if let (Ok(a), Ok(b)) = (serde_json::to_value(self), serde_json::to_value(other)) {
            walk("", &a, &b, &mut out);
        }
        out
    }

    /// Opponents from the population each individual meets in generation
    /// `g`: `training.opponents`, or `training.final_opponents` in the last
    /// generation when that is set.
    pub fn opponents_in(&self, g: u32) -> u32 {
        let t = &self.training;
        if t.final_opponents > 0 && g + 1 == self.generations {
            t.final_opponents
        } else {
            t.opponents
        }
    }

    /// The game of the tournament (and of the replays of its games): the
    /// run's game with `training.max_ticks`, when set. The absolute fitness
    /// against KB is measured in `game` itself.
    pub fn tournament_game(&self) -> GameConfig {
        match self.training.max_ticks {
            0 => self.game.clone(),
            ticks => GameConfig {
                max_ticks: ticks,
                ..self.game.clone()
            },
        }
    }

    /// Hall-of-fame opponents per individual per generation (0 when off).
    pub fn hall_opponents(&self) -> u32 {
        if self.training.hall_of_fame.size == 0 {
            0
        } else {
            self.training.hall_of_fame.opponents
        }
    }
}

/// A world as people write it: `fig6`, `random:7`.
pub fn world_name(spec: &WorldSpec) -> String {
    match spec {
        WorldSpec::Named(n) => n.clone(),
        WorldSpec::Random { random } => format!("random:{random}"),
    }
}

/// The formats a run configuration file can be written in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    Toml,
    Json,
}

impl Format {
    /// JSON for a name ending in `.json`, TOML otherwise.
    pub fn of_file_name(name: &str) -> Format {
        if name.ends_with(".json") {
            Format::Json
        } else {
            Format::Toml
        }
    }
}

impl RunConfig {
    /// Reads a configuration from text (unknown fields are errors that
    /// name the field's path) and validates it.
    pub fn parse(text: &str, format: Format) -> Result<RunConfig, ConfigError> {
        let config: RunConfig = match format {
            Format::Json => {
                let mut de = serde_json::Deserializer::from_str(text);
                serde_path_to_error::deserialize(&mut de).map_err(|e| {
                    config_error(
                        path_or_top(e.path().to_string()),
                        e.into_inner().to_string(),
                    )
                })?
            }
            Format::Toml => {
                let de = toml::Deserializer::parse(text)
                    .map_err(|e| config_error("(file)", e.to_string().trim_end().to_string()))?;
                serde_path_to_error::deserialize(de).map_err(|e| {
                    config_error(
                        path_or_top(e.path().to_string()),
                        e.into_inner().message().to_string(),
                    )
                })?
            }
        };
        config.validate()?;
        Ok(config)
    }
}

/// Whether a document (TOML or JSON) writes the dotted `key`, e.g.
/// `game.engine`: a file that leaves a run's engine unsaid continues a
/// stored run on the engine it was created with. A document that cannot be
/// read writes nothing (reading it reports why).
pub fn names(text: &str, format: Format, key: &str) -> bool {
    let doc: Option<serde_json::Value> = match format {
        Format::Json => serde_json::from_str(text).ok(),
        Format::Toml => toml::from_str(text).ok(),
    };
    doc.is_some_and(|doc| crate::experiment::leaf(&doc, key).is_some())
}

/// A document (a run configuration or an experiment, TOML or JSON) as
/// JSON text, with the command line's `--set KEY=VALUE` overrides applied:
/// each a dotted key of the document (tables made on the way) and a value
/// read as JSON (`60`, `true`, `"x"`, `{"random": 5}`) or, if it is not,
/// as text (`home`). What the key names is checked when the document is
/// read (an unknown key is an error naming it).
pub fn with_overrides(text: &str, format: Format, sets: &[String]) -> Result<String, ConfigError> {
    if sets.is_empty() {
        return Ok(text.to_string());
    }
    let mut doc: serde_json::Value = match format {
        Format::Json => {
            serde_json::from_str(text).map_err(|e| config_error("(file)", e.to_string()))?
        }
        Format::Toml => toml::from_str(text)
            .map_err(|e| config_error("(file)", e.to_string().trim_end().to_string()))?,
    };
    for set in sets {
        let (key, raw) = set
            .split_once('=')
            .ok_or_else(|| config_error("--set", format!("{set:?}: expected KEY=VALUE")))?;
        let key = key.trim();
        if key.is_empty() || key.split('.').any(str::is_empty) {
            return Err(config_error(
                "--set",
                format!("{set:?}: {key:?} is not a dotted key"),
            ));
        }
        let value = serde_json::from_str(raw.trim())
            .unwrap_or_else(|_| serde_json::Value::String(raw.trim().to_string()));
        crate::experiment::set_dotted(&mut doc, key, value);
    }
    Ok(doc.to_string())
}

fn path_or_top(path: String) -> String {
    if path == "." {
        "(top level)".into()
    } else {
        path
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field_of(text: &str, format: Format) -> String {
        RunConfig::parse(text, format).unwrap_err().field
    }

    #[test]
    fn overrides_set_dotted_keys_of_either_format() {
        let toml = "name = \"a\"\npopulation = 6\n[game]\nmax_ticks = 100\n";
        let sets = [
            "population=60".to_string(),
            "game.placement=home".into(),
            "world={\"random\": 5}".into(),
            "training.hall_of_fame.size = 2".into(),
        ];
        let json = with_overrides(toml, Format::Toml, &sets).unwrap();
        let c = RunConfig::parse(&json, Format::Json).unwrap();
        assert_eq!((c.population, c.game.max_ticks), (60, 100));
        assert_eq!(c.game.placement, arena::PlacementRule::Home);
        assert_eq!(c.world, WorldSpec::Random { random: 5 });
        assert_eq!(c.training.hall_of_fame.size, 2);
        // What a key names is checked as the file's own keys are.
        let json = with_overrides("{}", Format::Json, &["populaton=4".into()]).unwrap();
        assert_eq!(
            RunConfig::parse(&json, Format::Json).unwrap_err().field,
            "populaton"
        );
        for bad in ["population", "=4", "game..x=1"] {
            let e = with_overrides("{}", Format::Json, &[bad.into()]).unwrap_err();
            assert_eq!(e.field, "--set", "{bad}");
        }
        assert_eq!(
            with_overrides("x", Format::Json, &[]).unwrap(),
            "x",
            "no override: as it was"
        );
    }

    #[test]
    fn configs_are_validated_with_the_field_named() {
        assert!(RunConfig::default().validate().is_ok());
        // An unknown field is named by its path.
        assert_eq!(field_of(r#"{"populaton": 4}"#, Format::Json), "populaton");
        assert!(
            RunConfig::parse(r#"{"populaton": 4}"#, Format::Json)
                .unwrap_err()
                .reason
                .contains("unknown field `populaton`")
        );
        assert_eq!(field_of("population = 5", Format::Toml), "population");
        assert_eq!(
            field_of(r#"{"game": {"sensor_sectors": 3}}"#, Format::Json),
            "game.sensor_sectors"
        );
        assert_eq!(
            field_of(r#"{"mutation": {"weight_rate": 2}}"#, Format::Json),
            "mutation.weight_rate"
        );
        assert_eq!(field_of(r#"{"world": "moon"}"#, Format::Json), "world");
        let c = RunConfig::parse(r#"{"world": {"random": 3}, "population": 6}"#, Format::Json);
        assert_eq!(c.unwrap().validate().unwrap().len(), 1);
        assert_eq!(
            field_of("[training]\nopponnents = 2", Format::Toml),
            "training.opponnents"
        );
        assert_eq!(field_of("population = \"x\"", Format::Toml), "population");
        assert_eq!(field_of("population = [", Format::Toml), "(file)");
    }

    #[test]
    fn training_options_are_checked() {
        let cases = [
            (
                "population = 4\n[training]\nopponents = 4",
                "training.opponents",
            ),
            ("[training]\nopponents = 0", "training.opponents"),
            (
                "[training.hall_of_fame]\nsize = 1001",
                "training.hall_of_fame.size",
            ),
            (
                "[training.hall_of_fame]\nevery = 0",
                "training.hall_of_fame.every",
            ),
            (
                "[training.hall_of_fame]\nsize = 5\nopponents = 0",
                "training.hall_of_fame.opponents",
            ),
            // Checked with the hall off too: the value is stored and shown.
            (
                "[training.hall_of_fame]\nopponents = 65",
                "training.hall_of_fame.opponents",
            ),
            ("[training]\nworlds = [\"moon\"]", "training.worlds[0]"),
            (
                "[game]\nmax_ticks = 300\n[training]\nmax_ticks = 301",
                "training.max_ticks",
            ),
            (
                "population = 4\n[training]\npanel = true\nopponents = 3",
                "training.opponents",
            ),
        ];
        for (text, field) in cases {
            assert_eq!(field_of(text, Format::Toml), field, "{text}");
        }
        let ok = RunConfig::parse(
            "population = 6\n[training]\nopponents = 5\nworlds = [\"open\", { random = 4 }]\n[training.hall_of_fame]\nsize = 10\nevery = 2\nopponents = 3",
            Format::Toml,
        )
        .unwrap();
        let worlds = ok.validate().unwrap();
        assert_eq!(worlds.len(), 3);
        assert_eq!(worlds[1].name, "open");
        assert_eq!(ok.world_spec(2), Some(&WorldSpec::Random { random: 4 }));
        assert_eq!(ok.world_spec(3), None);
        assert_eq!(ok.hall_opponents(), 3);
        let summary = ok.training_summary();
        assert_eq!(summary.len(), 3);
        assert!(
            summary[2].1.ends_with("3 worlds: fig6, open, random:4"),
            "{summary:?}"
        );
        assert!(RunConfig::default().training_summary().is_empty());
        let short = RunConfig::parse("[training]\nmax_ticks = 200", Format::Toml).unwrap();
        assert_eq!(short.tournament_game().max_ticks, 200);
        assert_eq!(
            short.game.max_ticks, 1000,
            "KB is met in the run's own game"
        );
        assert_eq!(
            RunConfig::default().tournament_game(),
            GameConfig::default()
        );
    }

    #[test]
    fn differences_name_every_field_that_differs_filled_in() {
        let a = RunConfig::default();
        assert!(a.differences(&a.clone()).is_empty());
        // Absent is the default: a file that leaves a field out is the
        // configuration with the default written in (the engine's for new
        // runs).
        let b = RunConfig::parse("[game]\nplacement = \"anywhere\"", Format::Toml).unwrap();
        assert_eq!(
            a.differences(&b),
            vec![("game.engine".into(), "1".into(), "2".into())]
        );
        let b =
            RunConfig::parse("[game]\nplacement = \"anywhere\"\nengine = 1", Format::Toml).unwrap();
        assert!(a.differences(&b).is_empty());
        let c = RunConfig::parse(
            "population = 6\n[game]\nplacement = \"home\"\nengine = 1",
            Format::Toml,
        )
        .unwrap();
        assert_eq!(
            a.differences(&c),
            vec![
                (
                    "game.placement".into(),
                    "\"anywhere\"".into(),
                    "\"home\"".into()
                ),
                ("population".into(), "20".into(), "6".into()),
            ]
        );
        let stored = serde_json::to_string(&a).unwrap();
        assert!(
            stored.contains(r#""placement":"anywhere","home_min":0.4,"home_radius":1.0"#),
            "a configuration is stored with every field written out: {stored}"
        );
    }

    #[test]
    fn a_document_says_whether_it_names_a_key() {
        assert!(names("[game]\nengine = 1\n", Format::Toml, "game.engine"));
        assert!(!names(
            "[game]\nmax_ticks = 9\n",
            Format::Toml,
            "game.engine"
        ));
        assert!(!names("name = \"x\"\n", Format::Toml, "game.engine"));
        assert!(names(
            r#"{"game": {"engine": 2}}"#,
            Format::Json,
            "game.engine"
        ));
        assert!(!names(r#"{"game": 3}"#, Format::Json, "game.engine"));
        assert!(!names("not [ toml", Format::Toml, "game.engine"));
    }

    /// A document that names no engine gets the engine for new runs,
    /// whether it has a `game` table or not.
    #[test]
    fn a_document_without_an_engine_gets_the_engine_for_new_runs() {
        for text in ["", "population = 6", "[game]\nmax_ticks = 50"] {
            let c = RunConfig::parse(text, Format::Toml).unwrap();
            assert_eq!(c.game.engine, arena::Engine::FOR_NEW_RUNS, "{text:?}");
        }
        let c: RunConfig = serde_json::from_str(r#"{"name": "x"}"#).unwrap();
        assert_eq!(c.game.engine, arena::Engine::FOR_NEW_RUNS);
        let c = RunConfig::parse("[game]\nengine = 2", Format::Toml).unwrap();
        assert_eq!(c.game.engine, arena::Engine::V2);
        let e = RunConfig::parse("[game]\nengine = 5", Format::Toml).unwrap_err();
        assert!(e.to_string().contains("5 is not an engine"), "{e}");
    }

    #[test]
    fn the_default_configuration_is_the_papers() {
        // The paper's experiment, on the engine for new runs (the paper's
        // experiment in code names engine 1, its figures' engine).
        let mut c = RunConfig::parse("", Format::Toml).unwrap();
        assert_eq!(c.game.engine, arena::Engine::FOR_NEW_RUNS);
        c.game.engine = arena::Engine::V1;
        assert_eq!(c, RunConfig::default());
        assert_eq!((c.population, c.generations, c.seed), (20, 500, 1));
        assert_eq!(c.training, TrainingConfig::default());
        assert_eq!(c.hall_opponents(), 0);
    }
}
