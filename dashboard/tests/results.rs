//! The experiment charts of `dashboard::results`: what each draws for
//! several arms (bands, mean lines, seeds on demand).

use dashboard::charts::{AbsolutePoint, GenerationPoint};
use dashboard::results::{AbsoluteSeries, ArmSeries, absolute_recipes_svg, arms_wins_svg};

fn generations(wins: &[u32]) -> Vec<GenerationPoint> {
    wins.iter()
        .enumerate()
        .map(|(g, &w)| GenerationPoint {
            generation: g as u32,
            best: 1.0,
            mean: 0.5,
            poorest: 0.0,
            wins: w,
            positive: w,
        })
        .collect()
}

fn measured(rates: &[f64]) -> Vec<AbsolutePoint> {
    rates
        .iter()
        .enumerate()
        .map(|(i, &r)| AbsolutePoint {
            generation: 10 * i as u32,
            win_rate: r,
            low: r - 0.1,
            high: r + 0.1,
        })
        .collect()
}

fn count(svg: &str, tag: &str) -> usize {
    svg.matches(&format!("<{tag}")).count()
}

#[test]
fn games_won_are_drawn_per_arm_as_a_band_and_a_mean() {
    let arms = [
        ArmSeries {
            label: "a".into(),
            seeds: vec![generations(&[1, 2, 3]), generations(&[3, 4, 5])],
        },
        ArmSeries {
            label: "b".into(),
            seeds: vec![generations(&[0, 0, 1]), generations(&[2, 2, 2])],
        },
    ];
    let plain = arms_wins_svg(&arms, false).unwrap();
    assert!(plain.contains("Games won per generation"), "{plain}");
    assert!(plain.contains("a (mean of 2 seeds; band: their spread)"));
    assert!(plain.contains("b (mean of 2 seeds; band: their spread)"));
    assert_eq!(count(&plain, "polygon"), 2, "one band an arm");
    // With the seeds: one thin line more for each of the four.
    let seeds = arms_wins_svg(&arms, true).unwrap();
    assert_eq!(count(&seeds, "polyline"), count(&plain, "polyline") + 4);
    assert!(arms_wins_svg(&[], false).is_err());
}

#[test]
fn absolute_fitness_has_a_band_of_the_seeds_and_shows_them_on_demand() {
    let recipes = [
        AbsoluteSeries {
            label: "two".into(),
            seeds: vec![measured(&[0.1, 0.3]), measured(&[0.2, 0.5])],
        },
        AbsoluteSeries {
            label: "one".into(),
            seeds: vec![measured(&[0.4, 0.4])],
        },
    ];
    let plain = absolute_recipes_svg(&recipes, false).unwrap();
    // A band for the recipe of two seeds; one seed has no spread to show.
    assert_eq!(count(&plain, "polygon"), 1, "{plain}");
    assert!(plain.contains("two (mean of 2 seeds; band: their spread)"));
    let seeds = absolute_recipes_svg(&recipes, true).unwrap();
    assert_eq!(count(&seeds, "polyline"), count(&plain, "polyline") + 3);
    assert!(absolute_recipes_svg(&[], true).is_err());
}
