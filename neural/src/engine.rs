//! Engine versions (docs/MODEL.md §7): which arithmetic computes a game.
//!
//! The model (the paper's equations and our readings) is one; how it is
//! computed is versioned, because a run must continue to exactly the
//! results it started with, and every faster way to compute a network or a
//! sensor rounds differently. A run records its engine, and a worker plays
//! a game with the engine the game names.
//!
//! * **Engine 1** is the first release's arithmetic, frozen: networks in
//!   `f64`, each neuron's terms in four interleaved partial sums, the
//!   platform's `exp`, `sin` and `cos`. Its results never change.
//! * **Engine 2** computes the same model, in the same order of sums, in
//!   `f32`, with its own `exp`, `sin` and `cos` made of basic IEEE
//!   operations only ([`crate::det`]). No fused multiply-add and no call
//!   into the platform's math library, so it gives the same bits on every
//!   CPU, in debug and release builds.
//! * **Engine 3** computes the same model faster, with the same bits on
//!   every CPU as engine 2 (basic IEEE operations only): its sensor tests
//!   every wall and disc against every sector boundary at once in
//!   fixed-width lanes, and its network adds each nonzero input into the
//!   neurons that read it, so that a sensor's zeros cost nothing. It rounds
//!   differently from engine 2 (docs/MODEL.md §7 says where).

use core::fmt;
use serde::{Deserialize, Serialize};

/// A numerical engine. Written as its number (`1`, `2`, `3`) in configurations
/// and on the wire.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize,
)]
#[serde(try_from = "u32", into = "u32")]
pub enum Engine {
    /// The first release's arithmetic, frozen (every run stored before
    /// engine versions existed is an engine-1 run).
    #[default]
    V1 = 1,
    /// `f32`, its own `exp`, `sin` and `cos`: the same bits on every CPU.
    V2 = 2,
    /// Engine 2's arithmetic, shaped for speed: lane loops in the sensor, a
    /// network that skips zero inputs; the same bits on every CPU.
    V3 = 3,
}

impl Engine {
    /// Every engine this build has, oldest first.
    pub const ALL: [Engine; 3] = [Engine::V1, Engine::V2, Engine::V3];
    /// The newest engine.
    pub const NEWEST: Engine = Engine::V3;
    /// The engine of a run whose configuration document names none (a run
    /// created through the API, the coordinator's `--run-config`, an
    /// experiment or `evoctf experiment --config`): engine 2, the same bits
    /// on every CPU, so that workers of any kind agree game for game. A
    /// stored run always names its engine; `GameConfig::default()` in code,
    /// the paper's experiment (the coordinator's default run, `evoctf
    /// experiment` without a file) and the committed recipes are engine 1,
    /// the engine their published figures were computed on.
    pub const FOR_NEW_RUNS: Engine = Engine::V2;

    /// [`Engine::FOR_NEW_RUNS`], for serde's `default`.
    pub fn for_new_runs() -> Engine {
        Engine::FOR_NEW_RUNS
    }

    /// The engine's number.
    pub const fn number(self) -> u32 {
        self as u32
    }

    /// The engine numbered `n`, if this build has it.
    pub fn from_number(n: u32) -> Option<Engine> {
        Engine::ALL.into_iter().find(|e| e.number() == n)
    }
}

impl From<Engine> for u32 {
    fn from(engine: Engine) -> u32 {
        engine.number()
    }
}

impl TryFrom<u32> for Engine {
    type Error = EngineNumberError;
    fn try_from(n: u32) -> Result<Engine, EngineNumberError> {
        Engine::from_number(n).ok_or(EngineNumberError(n))
    }
}

/// A set of engines: those a worker has.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct EngineSet(u32);

impl EngineSet {
    /// Every engine this build has.
    pub const ALL: EngineSet =
        EngineSet((1 << Engine::V1 as u32) | (1 << Engine::V2 as u32) | (1 << Engine::V3 as u32));

    /// `engine` alone.
    pub const fn only(engine: Engine) -> EngineSet {
        EngineSet(1 << engine as u32)
    }

    pub const fn contains(self, engine: Engine) -> bool {
        self.0 & (1 << engine as u32) != 0
    }

    /// The engines of this build among `numbers` (others are ignored:
    /// a newer worker may have engines this build does not).
    pub fn of_numbers(numbers: impl IntoIterator<Item = u32>) -> EngineSet {
        EngineSet(
            numbers
                .into_iter()
                .filter_map(Engine::from_number)
                .fold(0, |set, e| set | (1 << e as u32)),
        )
    }

    pub const fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// The engines in the set, oldest first.
    pub fn iter(self) -> impl Iterator<Item = Engine> {
        Engine::ALL.into_iter().filter(move |&e| self.contains(e))
    }
}

impl fmt::Display for EngineSet {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, e) in self.iter().enumerate() {
            if i > 0 {
                f.write_str(", ")?;
            }
            write!(f, "{e}")?;
        }
        Ok(())
    }
}

/// A number that names no engine of this build.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("{0} is not an engine this build has (it has 1, 2 and 3)")]
pub struct EngineNumberError(pub u32);

impl fmt::Display for Engine {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.number())
    }
}

impl core::str::FromStr for Engine {
    type Err = alloc::string::String;
    fn from_str(s: &str) -> Result<Engine, Self::Err> {
        let n: u32 = s
            .trim()
            .parse()
            .map_err(|_| alloc::format!("{s:?} is not an engine: 1, 2 or 3"))?;
        Engine::try_from(n).map_err(|e| alloc::format!("{e}"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn engines_are_written_and_read_as_their_numbers() {
        assert_eq!(serde_json::to_string(&Engine::V2).unwrap(), "2");
        assert_eq!(serde_json::from_str::<Engine>("1").unwrap(), Engine::V1);
        let err = serde_json::from_str::<Engine>("4").unwrap_err().to_string();
        assert!(err.contains("4 is not an engine this build has"), "{err}");
        assert_eq!("3".parse::<Engine>().unwrap(), Engine::V3);
        assert_eq!("2".parse::<Engine>().unwrap(), Engine::V2);
        assert!(
            "two"
                .parse::<Engine>()
                .unwrap_err()
                .contains("not an engine")
        );
        assert_eq!(Engine::default(), Engine::V1);
    }

    #[test]
    fn a_set_of_engines_keeps_those_of_this_build() {
        let set = EngineSet::of_numbers([2, 9, 0]);
        assert!(set.contains(Engine::V2) && !set.contains(Engine::V1));
        assert_eq!(set.to_string(), "2");
        assert!(EngineSet::of_numbers([7]).is_empty());
        assert_eq!(
            EngineSet::ALL.iter().collect::<alloc::vec::Vec<_>>(),
            Engine::ALL
        );
        assert!(EngineSet::only(Engine::V1).contains(Engine::V1));
    }
}
