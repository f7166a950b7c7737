//! An experiment: one run configuration played with several seeds, and
//! optionally swept over values of its keys (the product of the values,
//! each with every seed), each run's champion measured by §V-C when it
//! ends. What a researcher compares: arms (one setting of the swept keys)
//! of seeds. Plain data and pure functions: the coordinator stores and
//! runs what [`ExperimentSpec::runs`] plans, `evoctf experiment` plays the
//! same configurations in one process.

use crate::config::{ConfigError, Format, RunConfig, config_error};
use arena::{World, WorldSpec};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::collections::BTreeMap;

/// Most runs an experiment may plan (arms × seeds).
pub const MAX_RUNS: usize = 1000;
/// The longest experiment name, in characters.
pub const MAX_NAME: usize = 120;
/// Evaluation games per world, at most.
pub const MAX_GAMES: u32 = 100_000;
/// Unseen worlds an experiment may name.
pub const MAX_UNSEEN: usize = 16;

/// What an experiment is, as it is written (`POST /api/experiments`, or
/// `coordinator --experiment FILE.toml`) and stored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentSpec {
    pub name: String,
    /// A run configuration document (every field optional, as for a run),
    /// without `name` and `seed`: the runs take theirs from the experiment.
    #[serde(default = "empty_object")]
    pub config: Value,
    /// Run seeds: every arm is run once with each.
    pub seeds: Vec<u64>,
    /// Dotted keys of the configuration, each with its values: the arms
    /// are their product.
    #[serde(default)]
    pub sweep: BTreeMap<String, Vec<Value>>,
    /// Worlds the champions are also measured in (`open`, `random:SEED`);
    /// none may be a run's training world.
    #[serde(default)]
    pub unseen: Vec<String>,
    /// Evaluation games against KB per world (§V-C: 240).
    #[serde(default = "default_games")]
    pub games: u32,
    /// The seed of the evaluation's placements (that of `evoctf
    /// experiment --eval-seed`, 1 by default).
    #[serde(default = "one")]
    pub eval_seed: u64,
}

fn empty_object() -> Value {
    Value::Object(serde_json::Map::new())
}

fn default_games() -> u32 {
    240
}

fn one() -> u64 {
    1
}

/// One run of an experiment: its arm, seed and configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedRun {
    /// The arm's settings as `key=value,…` (empty without a sweep).
    pub arm: String,
    pub seed: u64,
    /// Filled in: named `NAME/ARM/seed-N` (`NAME/seed-N` without a sweep).
    pub config: RunConfig,
}

impl ExperimentSpec {
    /// Reads an experiment from text (unknown fields are errors naming
    /// their path), checked as [`ExperimentSpec::runs`] checks it.
    pub fn parse(text: &str, format: Format) -> Result<ExperimentSpec, ConfigError> {
        let spec: ExperimentSpec = match format {
            Format::Json => {
                let mut de = serde_json::Deserializer::from_str(text);
                serde_path_to_error::deserialize(&mut de)
                    .map_err(|e| config_error(e.path().to_string(), e.into_inner().to_string()))?
            }
            Format::Toml => {
                let de = toml::Deserializer::parse(text)
                    .map_err(|e| config_error("(file)", e.to_string().trim_end().to_string()))?;
                serde_path_to_error::deserialize(de).map_err(|e| {
                    config_error(e.path().to_string(), e.into_inner().message().to_string())
                })?
            }
        };
        spec.runs()?;
        Ok(spec)
    }

    /// The arms: each a label and its settings, in the sweep's order (keys
    /// sorted, values as given; the last key varies fastest).
    pub fn arms(&self) -> Vec<(String, Vec<(String, Value)>)> {
        let mut arms: Vec<Vec<(String, Value)>> = vec![Vec::new()];
        for (key, values) in &self.sweep {
            arms = arms
                .into_iter()
                .flat_map(|arm| {
                    values.iter().map(move |v| {
                        let mut next = arm.clone();
                        next.push((key.clone(), v.clone()));
                        next
                    })
                })
                .collect();
        }
        arms.into_iter()
            .map(|settings| {
                let label = settings
                    .iter()
                    .map(|(k, v)| format!("{k}={}", value_label(v)))
                    .collect::<Vec<_>>()
                    .join(",");
                (label, settings)
            })
            .collect()
    }

    /// The unseen worlds, read.
    pub fn unseen_worlds(&self) -> Result<Vec<WorldSpec>, ConfigError> {
        self.unseen
            .iter()
            .enumerate()
            .map(|(i, text)| {
                let field = format!("unseen[{i}]");
                let spec: WorldSpec = text
                    .parse()
                    .map_err(|e: arena::WorldError| config_error(&field, e.to_string()))?;
                World::from_spec(&spec).map_err(|e| config_error(&field, e.to_string()))?;
                Ok(spec)
            })
            .collect()
    }

    /// Every run the experiment plans, arm by arm and seed by seed, each
    /// configuration checked; the first problem is named (`config.…`,
    /// `sweep.KEY[i]`, `seeds[i]`, `unseen[i]`).
    pub fn runs(&self) -> Result<Vec<PlannedRun>, ConfigError> {
        let chars = self.name.chars().count();
        if chars == 0 || chars > MAX_NAME || self.name.chars().any(char::is_control) {
            return Err(config_error(
                "name",
                format!("must be 1 to {MAX_NAME} characters without control characters"),
            ));
        }
        if self.name.contains('/') {
            return Err(config_error(
                "name",
                "must not contain `/` (it separates the parts of the runs' names)",
            ));
        }
        let Value::Object(base) = &self.config else {
            return Err(config_error(
                "config",
                "expected a table of the run configuration",
            ));
        };
        for key in ["name", "seed"] {
            if base.contains_key(key) {
                return Err(config_error(
                    format!("config.{key}"),
                    "an experiment's runs take their names and seeds from the experiment (`name`, `seeds`)",
                ));
            }
        }
        if self.seeds.is_empty() {
            return Err(config_error("seeds", "give at least one seed"));
        }
        for (i, seed) in self.seeds.iter().enumerate() {
            if self.seeds[..i].contains(seed) {
                return Err(config_error(
                    format!("seeds[{i}]"),
                    format!("seed {seed} is given twice"),
                ));
            }
        }
        if self.games == 0 || self.games > MAX_GAMES {
            return Err(config_error(
                "games",
                format!("must be within 1..={MAX_GAMES}, found {}", self.games),
            ));
        }
        let defaults = serde_json::to_value(RunConfig::default()).unwrap_or(Value::Null);
        for (key, values) in &self.sweep {
            let field = format!("sweep.{key}");
            if key == "name" || key == "seed" {
                return Err(config_error(
                    field,
                    "the runs' names and seeds are the experiment's",
                ));
            }
            leaf(&defaults, key)
                .ok_or_else(|| config_error(&field, "the run configuration has no such key"))?;
            if values.is_empty() {
                return Err(config_error(field, "give at least one value"));
            }
            for (i, v) in values.iter().enumerate() {
                if values[..i].contains(v) {
                    return Err(config_error(
                        format!("{field}[{i}]"),
                        format!("{v} is given twice"),
                    ));
                }
            }
        }
        let arms = self.arms();
        let planned = arms.len().saturating_mul(self.seeds.len());
        if planned > MAX_RUNS {
            return Err(config_error(
                "sweep",
                format!(
                    "plans {planned} runs ({} arms × {} seeds); at most {MAX_RUNS}",
                    arms.len(),
                    self.seeds.len()
                ),
            ));
        }
        if self.unseen.len() > MAX_UNSEEN {
            return Err(config_error(
                "unseen",
                format!("{} worlds; at most {MAX_UNSEEN}", self.unseen.len()),
            ));
        }
        let unseen = self.unseen_worlds()?;
        let mut runs = Vec::with_capacity(planned);
        for (label, settings) in &arms {
            let mut doc = self.config.clone();
            for (key, value) in settings {
                set_dotted(&mut doc, key, value.clone());
            }
            for &seed in &self.seeds {
                let name = if label.is_empty() {
                    format!("{}/seed-{seed}", self.name)
                } else {
                    format!("{}/{label}/seed-{seed}", self.name)
                };
                let mut doc = doc.clone();
                if let Value::Object(map) = &mut doc {
                    map.insert("name".into(), Value::String(name));
                    map.insert("seed".into(), Value::from(seed));
                }
                let config = RunConfig::parse(&doc.to_string(), Format::Json).map_err(|e| {
                    let within = if label.is_empty() {
                        String::new()
                    } else {
                        format!(" (in the arm {label})")
                    };
                    config_error(
                        format!("config.{}", e.field),
                        format!("{}{within}", e.reason),
                    )
                })?;
                for (i, world) in unseen.iter().enumerate() {
                    let trained = std::iter::once(&config.world)
                        .chain(&config.training.worlds)
                        .any(|w| w == world);
                    if trained {
                        return Err(config_error(
                            format!("unseen[{i}]"),
                            format!(
                                "{} is a training world of the runs; an unseen world is one they never trained in",
                                self.unseen[i]
                            ),
                        ));
                    }
                }
                runs.push(PlannedRun {
                    arm: label.clone(),
                    seed,
                    config,
                });
            }
        }
        Ok(runs)
    }
}

/// The value at a dotted key of a configuration document, if it has one.
pub fn leaf<'a>(doc: &'a Value, key: &str) -> Option<&'a Value> {
    key.split('.').try_fold(doc, |at, part| {
        (!part.is_empty()).then(|| at.get(part)).flatten()
    })
}

/// Sets a dotted key of a configuration document, making the tables on
/// its way.
pub fn set_dotted(doc: &mut Value, key: &str, value: Value) {
    let mut at = doc;
    let mut parts = key.split('.').peekable();
    while let Some(part) = parts.next() {
        if !at.is_object() {
            *at = empty_object();
        }
        let Value::Object(map) = at else {
            return;
        };
        if parts.peek().is_none() {
            map.insert(part.to_string(), value);
            return;
        }
        at = map.entry(part.to_string()).or_insert_with(empty_object);
    }
}

/// A value as an arm's label shows it: text bare, anything else as JSON.
fn value_label(v: &Value) -> String {
    match v {
        Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(json: &str) -> ExperimentSpec {
        ExperimentSpec::parse(json, Format::Json).unwrap()
    }

    fn field(json: &str) -> String {
        ExperimentSpec::parse(json, Format::Json).unwrap_err().field
    }

    #[test]
    fn a_sweep_plans_the_product_of_its_values_with_every_seed() {
        let s = spec(
            r#"{"name": "wr", "config": {"population": 6, "mutation": {"weight_rate": 0.2}},
                "seeds": [1, 2], "sweep": {"mutation.weight_rate": [0.05, 0.1], "world": ["fig6", {"random": 7}]}}"#,
        );
        let runs = s.runs().unwrap();
        let names: Vec<&str> = runs.iter().map(|r| r.config.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "wr/mutation.weight_rate=0.05,world=fig6/seed-1",
                "wr/mutation.weight_rate=0.05,world=fig6/seed-2",
                "wr/mutation.weight_rate=0.05,world={\"random\":7}/seed-1",
                "wr/mutation.weight_rate=0.05,world={\"random\":7}/seed-2",
                "wr/mutation.weight_rate=0.1,world=fig6/seed-1",
                "wr/mutation.weight_rate=0.1,world=fig6/seed-2",
                "wr/mutation.weight_rate=0.1,world={\"random\":7}/seed-1",
                "wr/mutation.weight_rate=0.1,world={\"random\":7}/seed-2",
            ]
        );
        let last = &runs[7].config;
        assert_eq!((last.seed, last.population), (2, 6));
        assert_eq!(last.mutation.weight_rate, 0.1);
        assert_eq!(last.world, WorldSpec::Random { random: 7 });
        assert_eq!(s.arms().len(), 4);
        assert_eq!((s.games, s.eval_seed), (240, 1), "the §V-C defaults");
    }

    #[test]
    fn without_a_sweep_one_arm_of_seeds_from_toml() {
        let s = ExperimentSpec::parse(
            "name = \"paper\"\nseeds = [3, 4]\nunseen = [\"open\"]\n[config]\ngenerations = 5\n",
            Format::Toml,
        )
        .unwrap();
        let runs = s.runs().unwrap();
        assert_eq!(runs.len(), 2);
        assert_eq!(runs[0].arm, "");
        assert_eq!(runs[1].config.name, "paper/seed-4");
        assert_eq!(runs[1].config.generations, 5);
        assert_eq!(
            s.unseen_worlds().unwrap(),
            [WorldSpec::Named("open".into())]
        );
    }

    #[test]
    fn every_problem_is_named() {
        for (json, want) in [
            (r#"{"name": "", "seeds": [1]}"#, "name"),
            (r#"{"name": "a/b", "seeds": [1]}"#, "name"),
            (r#"{"name": "a", "seeds": []}"#, "seeds"),
            (r#"{"name": "a", "seeds": [1, 1]}"#, "seeds[1]"),
            (r#"{"name": "a", "seeds": [1], "games": 0}"#, "games"),
            (r#"{"name": "a", "seeds": [1], "colour": 1}"#, "colour"),
            (
                r#"{"name": "a", "seeds": [1], "config": {"seed": 4}}"#,
                "config.seed",
            ),
            (
                r#"{"name": "a", "seeds": [1], "config": {"populaton": 4}}"#,
                "config.populaton",
            ),
            (
                r#"{"name": "a", "seeds": [1], "config": {"population": 3}}"#,
                "config.population",
            ),
            (
                r#"{"name": "a", "seeds": [1], "sweep": {"mutation.wieght_rate": [1]}}"#,
                "sweep.mutation.wieght_rate",
            ),
            (
                r#"{"name": "a", "seeds": [1], "sweep": {"seed": [1]}}"#,
                "sweep.seed",
            ),
            (
                r#"{"name": "a", "seeds": [1], "sweep": {"population": []}}"#,
                "sweep.population",
            ),
            (
                r#"{"name": "a", "seeds": [1], "sweep": {"population": [4, 4]}}"#,
                "sweep.population[1]",
            ),
            (
                r#"{"name": "a", "seeds": [1], "sweep": {"population": [4, 5]}}"#,
                "config.population",
            ),
            (
                r#"{"name": "a", "seeds": [1], "unseen": ["nowhere"]}"#,
                "unseen[0]",
            ),
            (
                r#"{"name": "a", "seeds": [1], "unseen": ["open", "fig6"]}"#,
                "unseen[1]",
            ),
            (
                r#"{"name": "a", "seeds": [1], "unseen": ["open","open","open","open","open","open","open","open","open","open","open","open","open","open","open","open","open"]}"#,
                "unseen",
            ),
        ] {
            assert_eq!(field(json), want, "{json}");
        }
        let e = ExperimentSpec::parse(
            r#"{"name": "a", "seeds": [1], "sweep": {"population": [4, 5]}}"#,
            Format::Json,
        )
        .unwrap_err();
        assert!(e.reason.contains("in the arm population=5"), "{e:?}");
        let many: Vec<u64> = (0..501).collect();
        let json =
            format!(r#"{{"name": "a", "seeds": {many:?}, "sweep": {{"population": [4, 6]}}}}"#);
        assert_eq!(field(&json), "sweep");
    }

    #[test]
    fn the_committed_experiment_plans_two_arms_of_three_seeds() {
        let s = ExperimentSpec::parse(
            include_str!("../../experiments/placement.toml"),
            Format::Toml,
        )
        .unwrap();
        let runs = s.runs().unwrap();
        assert_eq!(runs.len(), 6);
        assert_eq!(runs[5].config.name, "placement/game.placement=home/seed-3");
        assert_eq!(runs[5].config.game.placement, arena::PlacementRule::Home);
        assert_eq!(
            runs[0].config.game.placement,
            arena::PlacementRule::Anywhere
        );
    }

    #[test]
    fn a_dotted_key_makes_its_tables() {
        let mut doc = serde_json::json!({"game": {"max_ticks": 9}});
        set_dotted(&mut doc, "game.placement", Value::from("home"));
        set_dotted(&mut doc, "training.hall_of_fame.size", Value::from(2));
        assert_eq!(
            doc,
            serde_json::json!({"game": {"max_ticks": 9, "placement": "home"},
                               "training": {"hall_of_fame": {"size": 2}}})
        );
    }
}
