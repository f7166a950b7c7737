//! The dashboard's HTML pages, rendered from plain data. They work without
//! JavaScript (everything is in the first response); `static/dashboard.js`
//! keeps them live through server-sent events.

use std::fmt::Write;

/// The script the pages load from `/static/dashboard.js`.
pub const SCRIPT: &str = include_str!("../static/dashboard.js");

/// A run as the pages show it.
#[derive(Debug, Clone, PartialEq)]
pub struct RunCard {
    pub id: i64,
    pub name: String,
    pub status: String,
    pub generations_done: u32,
    pub generations: u32,
    pub population: usize,
    pub world: String,
    /// The training options in effect beyond the paper's cycle, as
    /// (option, what it does); empty for the paper's cycle.
    pub training: Vec<(String, String)>,
}

const STYLE: &str = r#"
body { font-family: system-ui, sans-serif; margin: 1.5rem auto; max-width: 1400px; color: #222; padding: 0 1rem; }
h1 { font-size: 1.4rem; } h2 { font-size: 1.1rem; margin-top: 1.5rem; }
a { color: #1f618d; } table { border-collapse: collapse; } td, th { padding: .3rem .6rem; border-bottom: 1px solid #eee; text-align: left; }
.status.running { color: #1e8449; } .status.paused { color: #b9770e; } .status.finished { color: #555; } .status.failed { color: #c0392b; }
.grid { display: grid; grid-template-columns: repeat(auto-fit, minmax(640px, 1fr)); gap: 1rem; }
.bad { color: #c0392b; } .good { color: #1e8449; }
form label { display: inline-block; margin: .2rem .8rem .2rem 0; } input { width: 8rem; }
svg { max-width: 100%; height: auto; }
"#;

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn head(title: &str) -> String {
    format!(
        "<!doctype html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{}</title><meta name=\"viewport\" content=\"width=device-width\"><style>{STYLE}</style><script src=\"/static/dashboard.js\"></script></head><body>\n",
        escape(title)
    )
}

/// `/`: every run, with status and progress, and a form to start one.
pub fn index_html(runs: &[RunCard]) -> String {
    let mut s = head("evoctf — runs");
    s.push_str("<h1>evoctf — evolving Capture the Flag controllers</h1>\n<p id=\"message\"></p>\n");
    s.push_str("<table id=\"runs\"><thead><tr><th>run</th><th>name</th><th>status</th><th>progress</th><th>speed</th><th></th></tr></thead><tbody>\n");
    for r in runs {
        let _ = writeln!(
            s,
            "<tr data-run=\"{id}\"><td><a href=\"/runs/{id}\">{id}</a></td><td>{}</td><td class=\"status {st}\">{st}</td><td><progress max=\"{g}\" value=\"{d}\"></progress> {d}/{g}</td><td class=\"rate\" data-run=\"{id}\"></td><td></td></tr>",
            escape(&r.name),
            id = r.id,
            st = escape(&r.status),
            g = r.generations,
            d = r.generations_done
        );
    }
    s.push_str("</tbody></table>\n");
    s.push_str(
        r#"<h2>New run</h2>
<form id="create">
<label>name <input name="name" value="my run"></label>
<label>seed <input name="seed" type="number" min="0" value="1"></label>
<label>population <input name="population" type="number" min="2" step="2" value="20"></label>
<label>generations <input name="generations" type="number" min="1" value="500"></label>
<label>world <input name="world" value="fig6" title="fig6, open"></label>
<label>token <input name="token" type="password" placeholder="if the server has one"></label>
<button type="submit">start</button>
</form>
<p><small>Every other field of the run configuration takes its default (the paper's experiment); POST the full JSON to <code>/api/runs</code> for more.</small></p>
<script>initRuns();</script>
</body></html>
"#,
    );
    s
}

/// `/runs/{id}`: the paper's Fig. 5 as two charts, the champion's network
/// (Fig. 2) with its download links, the workers.
pub fn run_html(
    run: &RunCard,
    fitness_svg: &str,
    wins_svg: &str,
    absolute_svg: &str,
    champion_svg: Option<&str>,
) -> String {
    let mut s = head(&format!("evoctf — run {} ({})", run.id, run.name));
    let _ = writeln!(
        s,
        "<p><a href=\"/\">← all runs</a></p>\n<h1>Run {id}: {name}</h1>\n<p id=\"message\"></p>\n<p>Status <span id=\"status\" class=\"status {st}\">{st}</span>; generation <span id=\"done\">{d}</span> of {g}; population {p}; world {w}. <button id=\"toggle\">{action}</button></p>",
        id = run.id,
        name = escape(&run.name),
        st = escape(&run.status),
        d = run.generations_done,
        g = run.generations,
        p = run.population,
        w = escape(&run.world),
        action = if run.status == "paused" {
            "resume"
        } else {
            "pause"
        },
    );
    if run.training.is_empty() {
        s.push_str("<p id=\"training\">Training: the paper's cycle (one opponent per individual, two reciprocal games).</p>\n");
    } else {
        s.push_str("<table id=\"training\"><tr><th>training option</th><th>in effect</th></tr>");
        for (option, what) in &run.training {
            let _ = write!(
                s,
                "<tr><td><code>{}</code></td><td>{}</td></tr>",
                escape(option),
                escape(what)
            );
        }
        s.push_str("</table>\n");
    }
    let _ = writeln!(
        s,
        "<div class=\"grid\"><div id=\"fitness\">{fitness_svg}</div><div id=\"wins\">{wins_svg}</div></div>"
    );
    let _ = writeln!(
        s,
        "<h2>Champion</h2><p>The fittest controller of the latest generation: <a href=\"/api/runs/{id}/champion\">genome JSON</a> · <a href=\"/api/runs/{id}/champion.dot\">Graphviz</a> · <a href=\"/api/runs/{id}/generations.csv\">statistics as CSV</a> · <button id=\"continue\">start a new run from this champion</button></p><div id=\"network\">{}</div>",
        champion_svg.unwrap_or("<p>No generation has finished yet.</p>"),
        id = run.id
    );
    let _ = writeln!(
        s,
        "<h2>Absolute fitness</h2><p>Every few generations the champion plays the knowledge-based controller (half the games with each colour, new places every game); the win rate with its 95 % interval.</p><div id=\"absolute\">{absolute_svg}</div>"
    );
    s.push_str(
        r#"<h2>The champion's games</h2>
<p>The latest champion's two tournament games (as red, then as green), replayed: the maze with every robot's path (Fig. 6) and, for the champion's first robot, what its range sensor sees (Fig. 4b: one wedge per sector, as far as the nearest object, coloured by its class).</p>
<p><label>game <select id="replay-index"><option value="0">champion red</option><option value="1">champion green</option></select></label>
<button id="replay-play">play</button> <input id="replay-tick" type="range" min="0" max="0" value="0" style="width: 30rem"> <span id="replay-info"></span></p>
<div class="grid"><div id="replay-arena"><p>No replay recorded yet.</p></div><div id="replay-sensor"></div></div>
"#,
    );
    let _ = writeln!(
        s,
        "<h2>Workers</h2><div id=\"workers\"></div>\n<script>initRun({});</script>\n</body></html>",
        run.id
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn card(training: Vec<(String, String)>) -> RunCard {
        RunCard {
            id: 3,
            name: "strong".into(),
            status: "running".into(),
            generations_done: 1,
            generations: 10,
            population: 60,
            world: "fig6".into(),
            training,
        }
    }

    #[test]
    fn the_run_page_shows_the_training_options() {
        let paper = run_html(&card(Vec::new()), "", "", "", None);
        assert!(paper.contains("Training: the paper's cycle"), "{paper}");
        let strong = run_html(
            &card(vec![(
                "training.opponents".into(),
                "6 opponents <from> the population".into(),
            )]),
            "",
            "",
            "",
            None,
        );
        assert!(strong.contains("<td><code>training.opponents</code></td><td>6 opponents &lt;from&gt; the population</td>"), "{strong}");
        assert!(!strong.contains("the paper's cycle"));
    }
}
