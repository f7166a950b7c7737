//! Drawings as SVG text: deterministic output (fixed decimals, fixed element
//! order) so it can be snapshot-tested and cached.

use arena::{Replay, Team, Winner};
use std::fmt::Write;

/// Pixels per metre.
const SCALE: f32 = 100.0;
const MARGIN: f32 = 20.0;
const TITLE: f32 = 28.0;

fn colour(team: Team) -> &'static str {
    match team {
        Team::Red => "#c0392b",
        Team::Green => "#1e8449",
    }
}

/// The paper's Fig. 6 for one game: the maze, both goals, every robot's
/// path (red and green), where each started (hollow) and ended (filled, with
/// its heading), and the winner.
///
/// The one drawing of a replay: the dashboard shows this very SVG and plays
/// it by moving its marks. Inside `g.world` the units are the replay's own,
/// millimetres with y up, so a tick's pose is written as it is stored:
/// each `polyline.path` (its robot in `data-robot`) holds every position of
/// the game, and each `g.robot` is placed by
/// `translate(x_mm y_mm) rotate(heading°)`.
pub fn replay_svg(replay: &Replay) -> String {
    let w = replay.world.width * SCALE + 2.0 * MARGIN;
    let h = replay.world.height * SCALE + 2.0 * MARGIN + TITLE;
    // Millimetres to pixels, y flipped (a stroke of `px(n)` is n pixels).
    let px = |pixels: f32| pixels * 1000.0 / SCALE;
    let mm = |metres: f32| (metres * 1000.0).round() as i64;
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {w:.0} {h:.0}" width="{w:.0}" height="{h:.0}" font-family="sans-serif">"#
    );
    let winner = match replay.outcome.winner {
        Winner::Red => "red wins",
        Winner::Green => "green wins",
        Winner::Draw => "draw",
    };
    let _ = writeln!(
        s,
        r#"<text class="title" x="{MARGIN:.0}" y="20" font-size="16">{}, placement {} — {winner} after {} ticks</text>"#,
        escape(&replay.world.name),
        replay.placement,
        replay.outcome.ticks
    );
    let _ = writeln!(
        s,
        r#"<g class="world" transform="translate({MARGIN:.0} {:.0}) scale({:.1} -{:.1})">"#,
        TITLE + MARGIN + replay.world.height * SCALE,
        SCALE / 1000.0,
        SCALE / 1000.0
    );
    let _ = writeln!(
        s,
        r##"<rect x="0" y="0" width="{}" height="{}" fill="#fbfaf7" stroke="#222" stroke-width="{:.0}"/>"##,
        mm(replay.world.width),
        mm(replay.world.height),
        px(4.0)
    );
    for wall in &replay.world.walls {
        let _ = writeln!(
            s,
            r##"<line x1="{}" y1="{}" x2="{}" y2="{}" stroke="#222" stroke-width="{:.0}" stroke-linecap="round"/>"##,
            mm(wall.a[0]),
            mm(wall.a[1]),
            mm(wall.b[0]),
            mm(wall.b[1]),
            px(4.0)
        );
    }
    for (goal, team) in replay.goals.iter().zip([Team::Red, Team::Green]) {
        let _ = writeln!(
            s,
            r##"<circle class="goal" cx="{}" cy="{}" r="{}" fill="{}" stroke="#000" stroke-width="{:.0}"/>"##,
            mm(goal[0]),
            mm(goal[1]),
            mm(arena::config::GOAL_RADIUS),
            colour(team),
            px(1.5)
        );
    }
    let r = mm(arena::config::ROBOT_RADIUS);
    let sensed = replay.sensor.as_ref().map(|t| t.robot);
    for (i, track) in replay.robots.iter().enumerate() {
        let c = colour(track.team);
        let mut points = String::new();
        for (x, y) in track.x_mm.iter().zip(&track.y_mm) {
            let _ = write!(points, "{x},{y} ");
        }
        let _ = writeln!(
            s,
            r#"<polyline class="path" data-robot="{i}" points="{}" fill="none" stroke="{c}" stroke-width="{:.0}" stroke-opacity="0.8"/>"#,
            points.trim_end(),
            px(2.0)
        );
        let last = track.x_mm.len().saturating_sub(1);
        if let (Some(&x0), Some(&y0)) = (track.x_mm.first(), track.y_mm.first()) {
            let _ = writeln!(
                s,
                r#"<circle class="start" cx="{x0}" cy="{y0}" r="{r}" fill="none" stroke="{c}" stroke-width="{:.0}"/>"#,
                px(1.5)
            );
        }
        if let (Some(x), Some(y), Some(heading)) = (
            track.x_mm.get(last),
            track.y_mm.get(last),
            track.heading_mrad.get(last),
        ) {
            // The robot whose sensor the replay records is ringed.
            let ring = if sensed == Some(i) {
                format!(r##" stroke="#000" stroke-width="{:.0}""##, px(2.0))
            } else {
                String::new()
            };
            let _ = writeln!(
                s,
                r##"<g class="robot" data-robot="{i}" transform="translate({x} {y}) rotate({:.1})"><circle r="{r}" fill="{c}"{ring}/><line x1="0" y1="0" x2="{r}" y2="0" stroke="#fff" stroke-width="{:.0}"/></g>"##,
                f64::from(*heading) / 1000.0 * 180.0 / std::f64::consts::PI,
                px(2.0)
            );
        }
    }
    s.push_str("</g>\n</svg>\n");
    s
}

fn escape(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// A controller network drawn like the paper's Fig. 2: inputs in a column on
/// the left (the bias input on top), hidden neurons in the middle in
/// feed-forward layers, outputs on the right. Connections are coloured by
/// sign (blue positive, red negative) and as wide as their weight; those
/// that read a later neuron (feedback, previous step) are dashed curves.
/// Each non-input neuron shows its kind (L linear, S sigmoid, T step,
/// G gaussian) and, above 1, its delay τ.
pub fn network_svg(genome: &neural::Genome) -> String {
    use neural::Kind;
    let n = genome.neuron_count();
    let inputs = genome.inputs();
    let outputs = genome.outputs();
    // Layer of each neuron: inputs 0; a non-input neuron one past the deepest
    // earlier neuron it reads; outputs in a last column of their own.
    let mut layer = vec![0usize; n];
    for m in inputs..n {
        let row = genome.row(m).unwrap_or(&[]);
        let deepest = row
            .iter()
            .filter(|&&(k, _)| k < m)
            .map(|&(k, _)| layer[k])
            .max();
        layer[m] = deepest.map_or(1, |d| d + 1);
    }
    let hidden_depth = (inputs..n)
        .filter(|m| !outputs.contains(m))
        .map(|m| layer[m])
        .max()
        .unwrap_or(0);
    for &o in outputs {
        layer[o] = hidden_depth + 1;
    }
    let columns = hidden_depth + 2;
    let (w, h) = (760.0f32, 560.0f32);
    let (left, right, top, bottom) = (40.0f32, 90.0f32, 30.0f32, 20.0f32);
    let x_of = |l: usize| left + (w - left - right) * l as f32 / (columns - 1).max(1) as f32;
    // Positions: inputs spread over the full height (bias first), other
    // columns centred.
    let mut pos = vec![(0.0f32, 0.0f32); n + 1];
    let span = h - top - bottom;
    let input_step = span / inputs as f32;
    pos[n] = (x_of(0), top - 12.0); // bias
    for (i, p) in pos.iter_mut().enumerate().take(inputs) {
        *p = (x_of(0), top + input_step * (i as f32 + 0.5));
    }
    for l in 1..columns {
        let members: Vec<usize> = (inputs..n).filter(|&m| layer[m] == l).collect();
        let step = (span / members.len().max(1) as f32).min(60.0);
        let start = top + span / 2.0 - step * (members.len() as f32 - 1.0) / 2.0;
        for (j, &m) in members.iter().enumerate() {
            pos[m] = (x_of(l), start + step * j as f32);
        }
    }
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {w} {h}" width="{w}" height="{h}" font-family="sans-serif" font-size="11">"#
    );
    let _ = writeln!(
        s,
        r##"<rect width="{w}" height="{h}" fill="#fff"/><text x="{:.0}" y="14">{} neurons ({inputs} inputs, {} hidden, {} outputs), {} connections, δ = {}</text>"##,
        left + 30.0,
        n,
        n - inputs - outputs.len(),
        outputs.len(),
        genome.connection_count(),
        genome.max_delay()
    );
    let max_w = (inputs..n)
        .filter_map(|m| genome.row(m))
        .flat_map(|r| r.iter().map(|(_, v)| v.abs()))
        .fold(1e-9f64, f64::max);
    // Connections first, so neurons are drawn over them.
    for m in inputs..n {
        let Some(row) = genome.row(m) else { continue };
        for &(k, weight) in row {
            let (x1, y1) = pos[k];
            let (x2, y2) = pos[m];
            let colour = if weight > 0.0 { "#2471a3" } else { "#c0392b" };
            let width = 0.4 + 2.6 * (weight.abs() / max_w) as f32;
            if k < m || k == n {
                let _ = writeln!(
                    s,
                    r#"<line class="edge" x1="{x1:.1}" y1="{y1:.1}" x2="{x2:.1}" y2="{y2:.1}" stroke="{colour}" stroke-width="{width:.2}" stroke-opacity="0.55"/>"#
                );
            } else {
                // Reads a later neuron (or itself): the previous step's value.
                let (cx, cy) = ((x1 + x2) / 2.0, y1.min(y2) - 40.0 - (x1 - x2).abs() * 0.15);
                let _ = writeln!(
                    s,
                    r#"<path class="edge feedback" d="M{x1:.1},{y1:.1} Q{cx:.1},{cy:.1} {x2:.1},{y2:.1}" fill="none" stroke="{colour}" stroke-width="{width:.2}" stroke-opacity="0.6" stroke-dasharray="4 3"/>"#
                );
            }
        }
    }
    let r_in = (input_step * 0.4).clamp(0.8, 4.0);
    for (i, p) in pos.iter().enumerate().take(inputs) {
        let _ = writeln!(
            s,
            r##"<circle class="input" cx="{:.1}" cy="{:.1}" r="{r_in:.1}" fill="#aab7b8"><title>input {i}</title></circle>"##,
            p.0, p.1
        );
    }
    let _ = writeln!(
        s,
        r##"<circle class="bias" cx="{:.1}" cy="{:.1}" r="5" fill="#f4d03f" stroke="#7d6608"/><text x="{:.1}" y="{:.1}">1</text>"##,
        pos[n].0,
        pos[n].1,
        pos[n].0 + 8.0,
        pos[n].1 + 4.0
    );
    for m in inputs..n {
        let neuron = genome.neurons()[m];
        let (x, y) = pos[m];
        let letter = match neuron.kind {
            Kind::Linear => "L",
            Kind::Sigmoid => "S",
            Kind::Step => "T",
            Kind::Gaussian => "G",
            Kind::Input => "I",
        };
        let is_output = outputs.iter().position(|&o| o == m);
        let fill = if is_output.is_some() {
            "#d5f5e3"
        } else {
            "#fdebd0"
        };
        let _ = writeln!(
            s,
            r##"<g class="neuron"><circle cx="{x:.1}" cy="{y:.1}" r="10" fill="{fill}" stroke="#333"/><text x="{:.1}" y="{:.1}" font-weight="bold">{letter}</text><title>neuron {m}: {} (τ = {})</title></g>"##,
            x - 4.0,
            y + 4.0,
            neuron.kind,
            neuron.delay
        );
        if neuron.delay > 1 {
            let _ = writeln!(
                s,
                r#"<text x="{:.1}" y="{:.1}" font-size="9">τ{}</text>"#,
                x + 8.0,
                y - 8.0,
                neuron.delay
            );
        }
        if let Some(i) = is_output {
            let name = match i {
                0 => "left wheel".to_string(),
                1 => "right wheel".to_string(),
                i => format!("output {i}"),
            };
            let _ = writeln!(
                s,
                r#"<text x="{:.1}" y="{:.1}">{name}</text>"#,
                x + 14.0,
                y + 4.0
            );
        }
    }
    s.push_str("</svg>\n");
    s
}

/// The network in Graphviz's DOT language: one node per neuron, one edge
/// per connection, labelled with its weight.
pub fn network_dot(genome: &neural::Genome) -> String {
    let n = genome.neuron_count();
    let mut s =
        String::from("digraph controller {\n  rankdir=LR;\n  node [shape=circle, fontsize=10];\n");
    let _ = writeln!(s, "  bias [label=\"1\", shape=box];");
    for (i, neuron) in genome.neurons().iter().enumerate() {
        if i < genome.inputs() {
            let _ = writeln!(s, "  n{i} [label=\"in {i}\", shape=point];");
        } else {
            let role = genome
                .outputs()
                .iter()
                .position(|&o| o == i)
                .map(|k| format!(" out {k}"))
                .unwrap_or_default();
            let _ = writeln!(
                s,
                "  n{i} [label=\"{i} {}{} τ{}\"];",
                neuron.kind, role, neuron.delay
            );
        }
    }
    for m in genome.inputs()..n {
        let Some(row) = genome.row(m) else { continue };
        for &(k, w) in row {
            let from = if k == n {
                "bias".to_string()
            } else {
                format!("n{k}")
            };
            let colour = if w > 0.0 { "blue" } else { "red" };
            let _ = writeln!(s, "  {from} -> n{m} [label=\"{w:.3}\", color={colour}];");
        }
    }
    s.push_str("}\n");
    s
}
