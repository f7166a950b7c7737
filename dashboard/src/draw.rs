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
pub fn replay_svg(replay: &Replay) -> String {
    let w = replay.world.width * SCALE + 2.0 * MARGIN;
    let h = replay.world.height * SCALE + 2.0 * MARGIN + TITLE;
    // World (x right, y up) to SVG (y down), in pixels.
    let px = |x: f32| MARGIN + x * SCALE;
    let py = |y: f32| TITLE + MARGIN + (replay.world.height - y) * SCALE;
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
        r#"<text x="{MARGIN:.0}" y="20" font-size="16">{} — {winner} after {} ticks</text>"#,
        escape(&replay.world.name),
        replay.outcome.ticks
    );
    let _ = writeln!(
        s,
        r##"<rect x="{:.1}" y="{:.1}" width="{:.1}" height="{:.1}" fill="#fbfaf7" stroke="#222" stroke-width="4"/>"##,
        px(0.0),
        py(replay.world.height),
        replay.world.width * SCALE,
        replay.world.height * SCALE
    );
    for wall in &replay.world.walls {
        let _ = writeln!(
            s,
            r##"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="#222" stroke-width="4" stroke-linecap="round"/>"##,
            px(wall.a[0]),
            py(wall.a[1]),
            px(wall.b[0]),
            py(wall.b[1])
        );
    }
    for (goal, team) in replay.goals.iter().zip([Team::Red, Team::Green]) {
        let _ = writeln!(
            s,
            r##"<circle class="goal" cx="{:.1}" cy="{:.1}" r="{:.1}" fill="{}" stroke="#000" stroke-width="1.5"/>"##,
            px(goal[0]),
            py(goal[1]),
            arena::config::GOAL_RADIUS * SCALE,
            colour(team)
        );
    }
    for track in &replay.robots {
        let c = colour(track.team);
        let mut points = String::new();
        for (x, y) in track.x_mm.iter().zip(&track.y_mm) {
            let _ = write!(
                points,
                "{:.1},{:.1} ",
                px(*x as f32 / 1000.0),
                py(*y as f32 / 1000.0)
            );
        }
        let _ = writeln!(
            s,
            r#"<polyline class="path" points="{}" fill="none" stroke="{c}" stroke-width="2" stroke-opacity="0.8"/>"#,
            points.trim_end()
        );
        if let (Some(start), Some(end)) = (track.pose(0), track.pose(track.x_mm.len() - 1)) {
            let r = arena::config::ROBOT_RADIUS * SCALE;
            let _ = writeln!(
                s,
                r#"<circle class="start" cx="{:.1}" cy="{:.1}" r="{r:.1}" fill="none" stroke="{c}" stroke-width="1.5"/>"#,
                px(start.0),
                py(start.1)
            );
            let (ex, ey) = (px(end.0), py(end.1));
            let _ = writeln!(
                s,
                r#"<circle class="robot" cx="{ex:.1}" cy="{ey:.1}" r="{r:.1}" fill="{c}"/>"#
            );
            let _ = writeln!(
                s,
                r##"<line x1="{ex:.1}" y1="{ey:.1}" x2="{:.1}" y2="{:.1}" stroke="#fff" stroke-width="2"/>"##,
                ex + r * end.2.cos(),
                ey - r * end.2.sin()
            );
        }
    }
    s.push_str("</svg>\n");
    s
}

fn escape(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}
