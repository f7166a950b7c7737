//! The schemas of the two bodies whose JSON is not a plain derive: a run
//! configuration (every field optional, checked by `RunConfig::validate`)
//! and a genome document (`evoctf-genome/1`, checked by `neural::json`).
//! Their bounds are the constants those checks use, so the document and
//! the checks cannot drift apart; what JSON Schema cannot state (rules
//! across fields) is said in the descriptions. Every other body's schema
//! is derived from its type.

use utoipa::Number;
use utoipa::openapi::RefOr;
use utoipa::openapi::schema::{
    AdditionalProperties, ArrayBuilder, KnownFormat, ObjectBuilder, OneOfBuilder, Schema,
    SchemaFormat, Type,
};
use utoipa::{PartialSchema, ToSchema};

/// A run configuration, as `POST /api/runs` takes it.
#[derive(Debug)]
pub struct RunConfigSchema;

/// A genome in the `evoctf-genome/1` format.
#[derive(Debug)]
pub struct GenomeSchema;

/// Bytes, not text (a body of another media type than JSON).
#[derive(Debug)]
pub struct Binary;

impl PartialSchema for Binary {
    fn schema() -> RefOr<Schema> {
        ObjectBuilder::new()
            .schema_type(Type::String)
            .format(Some(SchemaFormat::KnownFormat(KnownFormat::Binary)))
            .into()
    }
}

impl ToSchema for Binary {}

fn integer(min: impl Into<Number>, max: impl Into<Number>) -> ObjectBuilder {
    ObjectBuilder::new()
        .schema_type(Type::Integer)
        .minimum(Some(min))
        .maximum(Some(max))
}

/// An `f32` bound as the decimal it is written as (0.3, not
/// 0.30000001192092896).
fn decimal(x: f32) -> f64 {
    x.to_string().parse().unwrap_or(f64::from(x))
}

fn number(min: impl Into<Number>, max: impl Into<Number>) -> ObjectBuilder {
    ObjectBuilder::new()
        .schema_type(Type::Number)
        .minimum(Some(min))
        .maximum(Some(max))
}

/// An object of exactly these properties, none required.
fn closed(properties: impl IntoIterator<Item = (&'static str, RefOr<Schema>)>) -> ObjectBuilder {
    properties.into_iter().fold(
        ObjectBuilder::new()
            .schema_type(Type::Object)
            .additional_properties(Some(AdditionalProperties::FreeForm(false))),
        |o, (name, schema)| o.property(name, schema),
    )
}

fn described(o: ObjectBuilder, text: &str) -> RefOr<Schema> {
    o.description(Some(text)).into()
}

/// `"fig6"`, `"open"` or `{"random": SEED}` (docs/MODEL.md §3.1).
fn world_spec() -> RefOr<Schema> {
    OneOfBuilder::new()
        .item(
            ObjectBuilder::new()
                .schema_type(Type::String)
                .enum_values(Some(["fig6", "open"])),
        )
        .item(closed([("random", integer(0u64, u64::MAX).into())]).required("random"))
        .into()
}

impl PartialSchema for RunConfigSchema {
    fn schema() -> RefOr<Schema> {
        use arena::config::limits as game;
        use evolution::config::{MAX_HALL, MAX_OPPONENTS, MAX_WORLDS, limits as run};
        let game = closed([
            (
                "robots_per_team",
                integer(*game::ROBOTS_PER_TEAM.start(), *game::ROBOTS_PER_TEAM.end()).into(),
            ),
            (
                "sensor_sectors",
                integer(*game::SENSOR_SECTORS.start(), *game::SENSOR_SECTORS.end()).into(),
            ),
            (
                "max_ticks",
                integer(*game::MAX_TICKS.start(), *game::MAX_TICKS.end()).into(),
            ),
            (
                "field_of_view",
                number(*game::FIELD_OF_VIEW.start(), *game::FIELD_OF_VIEW.end()).into(),
            ),
            (
                "sensor_range",
                number(*game::SENSOR_RANGE.start(), *game::SENSOR_RANGE.end()).into(),
            ),
            (
                "placement",
                described(
                    ObjectBuilder::new()
                        .schema_type(Type::String)
                        .enum_values(Some(["anywhere", "home"])),
                    "Where robots start: anywhere in free space at least 1 m from both goals (default; every run before the option), or home, by their own goal as in the paper's Fig. 4a",
                ),
            ),
            (
                "home_min",
                described(
                    number(
                        decimal(*game::HOME_MIN.start()),
                        decimal(*game::HOME_MIN.end()),
                    ),
                    "With placement home: the least distance of a robot from its own goal's centre, metres (default 0.4)",
                ),
            ),
            (
                "home_radius",
                described(
                    number(
                        decimal(*game::HOME_RADIUS.start()),
                        decimal(*game::HOME_RADIUS.end()),
                    ),
                    "With placement home: the greatest distance of a robot from its own goal's centre, metres, at least home_min + 0.1 (default 1)",
                ),
            ),
            (
                "engine",
                described(
                    integer(arena::Engine::V1.number(), arena::Engine::NEWEST.number()),
                    &format!(
                        "The engine that computes the run's games (docs/MODEL.md section 7): 1 (the first release's arithmetic, every figure of docs/RESULTS.md) or 2 (f32, the same bits on every CPU); a configuration that names none gets engine {}",
                        arena::Engine::FOR_NEW_RUNS
                    ),
                ),
            ),
        ]);
        let weight = || number(*run::FITNESS_WEIGHT.start(), *run::FITNESS_WEIGHT.end()).into();
        let fitness = closed([
            ("alpha", weight()),
            ("stuck_penalty", weight()),
            ("saturation_penalty", weight()),
            (
                "speed_bonus",
                described(
                    number(0.0, evolution::config::MAX_SPEED_BONUS),
                    "Beyond the paper: each win of a pair adds speed_bonus * (1 - ticks / max_ticks) to its Table 1 points (default 0: off)",
                ),
            ),
        ]);
        let absolute = closed([
            ("every", integer(0u32, u32::MAX).into()),
            (
                "games",
                integer(*run::ABSOLUTE_GAMES.start(), *run::ABSOLUTE_GAMES.end()).into(),
            ),
        ]);
        let opponents = || integer(1u32, MAX_OPPONENTS);
        let training = closed([
            (
                "opponents",
                described(
                    opponents(),
                    "Distinct opponents per individual (at most population - 1)",
                ),
            ),
            (
                "hall_of_fame",
                closed([
                    ("size", integer(0usize, MAX_HALL).into()),
                    ("every", integer(1u32, u32::MAX).into()),
                    ("opponents", opponents().into()),
                ])
                .into(),
            ),
            (
                "worlds",
                ArrayBuilder::new()
                    .items(world_spec())
                    .max_items(Some(MAX_WORLDS - 1))
                    .into(),
            ),
            (
                "panel",
                described(
                    ObjectBuilder::new().schema_type(Type::Boolean),
                    "Every individual meets the same opponents on the same seeds and worlds each generation (default false)",
                ),
            ),
            (
                "final_opponents",
                described(
                    integer(0u32, MAX_OPPONENTS),
                    "Opponents from the population in the last generation instead of opponents (0, default: as opponents; at most population - 1), so that the champion is chosen on a long record",
                ),
            ),
            (
                "max_ticks",
                described(
                    integer(0u32, *game::MAX_TICKS.end()),
                    "Ticks before a tournament game is a draw, at most game.max_ticks; 0 (default) is game.max_ticks. Games against KB keep game.max_ticks",
                ),
            ),
        ]);
        closed([
            (
                "name",
                ObjectBuilder::new()
                    .schema_type(Type::String)
                    .min_length(Some(*run::NAME_LENGTH.start()))
                    .max_length(Some(*run::NAME_LENGTH.end()))
                    .into(),
            ),
            ("seed", integer(0u64, u64::MAX).into()),
            (
                "population",
                integer(*run::POPULATION.start(), *run::POPULATION.end())
                    .multiple_of(Some(2))
                    .into(),
            ),
            (
                "generations",
                integer(*run::GENERATIONS.start(), *run::GENERATIONS.end()).into(),
            ),
            ("world", world_spec()),
            ("game", game.into()),
            ("fitness", fitness.into()),
            (
                "mutation",
                ObjectBuilder::new().schema_type(Type::Object).into(),
            ),
            ("init", ObjectBuilder::new().schema_type(Type::Object).into()),
            ("absolute_fitness", absolute.into()),
            (
                "seed_genomes",
                ArrayBuilder::new()
                    .items(
                        ObjectBuilder::new()
                            .schema_type(Type::String)
                            .pattern(Some("^[0-9a-f]{64}$")),
                    )
                    .into(),
            ),
            (
                "replays",
                ObjectBuilder::new().schema_type(Type::Boolean).into(),
            ),
            (
                "replays_every",
                described(
                    integer(*run::REPLAYS_EVERY.start(), *run::REPLAYS_EVERY.end()),
                    "With replays: the first, the last and every replays_every-th generation record them (default 20)",
                ),
            ),
            (
                "replays_on_change",
                described(
                    ObjectBuilder::new().schema_type(Type::Boolean),
                    "With replays: also every generation whose champion changed (default false)",
                ),
            ),
            (
                "training",
                described(
                    training,
                    "Training options (docs/MODEL.md §5), all off by default.",
                ),
            ),
        ])
        .description(Some(
            "Every field optional; defaults are the paper's experiment. Unknown fields are rejected.",
        ))
        .into()
    }
}

impl ToSchema for RunConfigSchema {
    fn name() -> std::borrow::Cow<'static, str> {
        "RunConfig".into()
    }
}

impl PartialSchema for GenomeSchema {
    fn schema() -> RefOr<Schema> {
        use neural::{MAX_DELAY, MAX_INPUTS, MAX_NEURONS, MAX_OUTPUTS};
        let neuron = closed([
            (
                "kind",
                ObjectBuilder::new()
                    .schema_type(Type::String)
                    .enum_values(Some(["input", "linear", "sigmoid", "step", "gaussian"]))
                    .into(),
            ),
            ("delay", integer(1u8, MAX_DELAY).into()),
        ])
        .required("kind");
        let meta = closed([
            ("id", ObjectBuilder::new().schema_type(Type::String).into()),
            ("run", ObjectBuilder::new().schema_type(Type::String).into()),
            (
                "generation",
                ObjectBuilder::new()
                    .schema_type(Type::Integer)
                    .minimum(Some(0))
                    .into(),
            ),
            (
                "fitness",
                ObjectBuilder::new().schema_type(Type::Number).into(),
            ),
            (
                "engine",
                described(
                    integer(arena::Engine::V1.number(), arena::Engine::NEWEST.number()),
                    "The engine its run computed it with (docs/MODEL.md section 7); absent: engine 1",
                ),
            ),
        ]);
        let number_list =
            || ArrayBuilder::new().items(ObjectBuilder::new().schema_type(Type::Number));
        [
            "format",
            "inputs",
            "max_delay",
            "neurons",
            "outputs",
            "weights",
        ]
        .into_iter()
        .fold(
            closed([
                (
                    "format",
                    ObjectBuilder::new()
                        .schema_type(Type::String)
                        .enum_values(Some([neural::FORMAT]))
                        .into(),
                ),
                ("inputs", integer(1usize, MAX_INPUTS).into()),
                ("max_delay", integer(1u8, MAX_DELAY).into()),
                (
                    "neurons",
                    ArrayBuilder::new()
                        .items(neuron)
                        .max_items(Some(MAX_NEURONS))
                        .into(),
                ),
                (
                    "outputs",
                    ArrayBuilder::new()
                        .items(
                            ObjectBuilder::new()
                                .schema_type(Type::Integer)
                                .minimum(Some(0)),
                        )
                        .min_items(Some(1))
                        .max_items(Some(MAX_OUTPUTS))
                        .into(),
                ),
                ("weights", ArrayBuilder::new().items(number_list()).into()),
                ("meta", meta.into()),
            ]),
            |o, field| o.required(field),
        )
        .description(Some(
            "The evoctf-genome/1 format (docs/MODEL.md §2). Rules across fields (a row of N + 1 weights per non-input neuron, delays within max_delay, outputs among the neurons) are checked on import and named in the error.",
        ))
        .into()
    }
}

impl ToSchema for GenomeSchema {
    fn name() -> std::borrow::Cow<'static, str> {
        "Genome".into()
    }
}
