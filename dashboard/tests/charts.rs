use dashboard::charts::{GenerationPoint, fitness_svg, wins_svg};

fn points() -> Vec<GenerationPoint> {
    (0..60u32)
        .map(|g| {
            let t = f64::from(g) / 60.0;
            GenerationPoint {
                generation: g,
                best: -2.0 + 5.0 * t,
                mean: -3.0 + 3.5 * t,
                poorest: -4.5 + 2.0 * t,
                wins: (g * 37 / 60).min(40),
                positive: (g / 3).min(20),
            }
        })
        .collect()
}

#[test]
fn fitness_chart_snapshot() {
    let svg = fitness_svg(&points()).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("</svg>"));
    for label in ["best", "mean", "poorest", "generation", "fitness"] {
        assert!(svg.contains(label), "{label}");
    }
    insta::assert_snapshot!(svg);
}

#[test]
fn wins_chart_snapshot() {
    let svg = wins_svg(&points(), 20).unwrap();
    for label in ["games won", "positive fitness", "P/2 = 10"] {
        assert!(svg.contains(label), "{label}");
    }
    insta::assert_snapshot!(svg);
}

#[test]
fn empty_charts_still_render() {
    assert!(fitness_svg(&[]).unwrap().starts_with("<svg"));
    assert!(wins_svg(&[], 20).unwrap().starts_with("<svg"));
}
