//! The committed recipes (`experiments/*.toml`, docs/RESULTS.md): the
//! paper's is exactly the default run, and every recipe is a valid run
//! configuration that keeps KB out of training and its unseen worlds out of
//! its training worlds.

use evolution::RunConfig;
use evolution::config::Format;

fn recipe(name: &str) -> RunConfig {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../experiments/").to_string() + name;
    let text = std::fs::read_to_string(&path).unwrap();
    RunConfig::parse(&text, Format::Toml).unwrap_or_else(|e| panic!("{path}: {e}"))
}

#[test]
fn the_paper_recipe_is_the_default_run() {
    assert_eq!(recipe("paper.toml"), RunConfig::default());
}

#[test]
fn the_strong_recipes_train_in_none_of_the_unseen_worlds() {
    for (file, placement) in [
        ("strong.toml", arena::PlacementRule::Anywhere),
        ("strong-home.toml", arena::PlacementRule::Home),
    ] {
        let strong = recipe(file);
        assert_eq!(strong.world, arena::WorldSpec::Named("fig6".into()));
        assert_eq!(strong.game.placement, placement, "{file}");
        for w in &strong.training.worlds {
            let name = evolution::config::world_name(w);
            assert!(
                ![
                    "open",
                    "random:9001",
                    "random:9002",
                    "random:9003",
                    "random:9004",
                    "random:9005"
                ]
                .contains(&name.as_str()),
                "{file}: {name} is one of `evoctf experiment`'s unseen worlds"
            );
        }
        assert!(strong.validate().is_ok());
        assert_eq!(
            strong.game.max_ticks, 1000,
            "{file}: measured against KB in the yardstick's 1000-tick games"
        );
    }
}

#[test]
fn every_recipe_tried_is_a_valid_run_configuration() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../experiments/tried");
    let mut n = 0;
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let name = path.file_name().unwrap().to_str().unwrap().to_string();
            let config = recipe(&format!("tried/{name}"));
            assert_eq!(
                format!("{}.toml", config.name),
                name,
                "a recipe is named as its file"
            );
            n += 1;
        }
    }
    assert!(n >= 10, "{n} recipes");
}

/// `strong.toml` is `strong-home.toml` played from anywhere, with more
/// generations (docs/RESULTS.md §5.2): the two files may not drift apart.
#[test]
fn the_anywhere_recipe_is_the_home_recipe_but_for_placement_and_length() {
    let mut home = recipe("strong-home.toml");
    let anywhere = recipe("strong.toml");
    home.name = anywhere.name.clone();
    home.generations = anywhere.generations;
    home.game.placement = anywhere.game.placement;
    assert_eq!(home, anywhere);
}
