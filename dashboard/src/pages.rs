//! The dashboard's HTML pages, rendered from plain data with maud, which
//! escapes every text it is given (only the SVG this crate draws goes in as
//! it is). They work without JavaScript (everything is in the first
//! response); `static/dashboard.js` keeps them live through server-sent
//! events.

use maud::{DOCTYPE, Markup, PreEscaped, html};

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
    /// The game in one line: where robots start, how long games last
    /// (`GameConfig::summary`).
    pub game: String,
    /// The training options in effect beyond the paper's cycle, as
    /// (option, what it does); empty for the paper's cycle.
    pub training: Vec<(String, String)>,
    pub tags: Vec<String>,
    /// The user's note, markdown.
    pub note: String,
    /// The run and generation it was forked from.
    pub forked_from: Option<(i64, u32)>,
    /// Why it failed, or was paused by the coordinator (not enough memory
    /// for its next close).
    pub error: Option<String>,
}

/// A note's markdown as HTML, without raw HTML: HTML in the note is shown
/// as its text (no script can ride in a note), and a link or image goes
/// only to `http(s):`, `mailto:` or a path of this site.
pub fn note_html(markdown: &str) -> String {
    use pulldown_cmark::{CowStr, Event, Options, Parser, Tag};
    fn safe(url: CowStr<'_>) -> CowStr<'_> {
        let lower = url.trim().to_ascii_lowercase();
        let scheme = lower.split_once(':').map(|(s, _)| s);
        let relative = match scheme {
            // A colon after a slash, a query or a fragment is no scheme.
            Some(s) => s.contains(['/', '?', '#']),
            None => true,
        };
        if relative || matches!(scheme, Some("http" | "https" | "mailto")) {
            url
        } else {
            CowStr::Borrowed("#")
        }
    }
    let options =
        Options::ENABLE_TABLES | Options::ENABLE_STRIKETHROUGH | Options::ENABLE_TASKLISTS;
    let events = Parser::new_ext(markdown, options).map(|event| match event {
        Event::Html(html) | Event::InlineHtml(html) => Event::Text(html),
        Event::Start(Tag::Link {
            link_type,
            dest_url,
            title,
            id,
        }) => Event::Start(Tag::Link {
            link_type,
            dest_url: safe(dest_url),
            title,
            id,
        }),
        Event::Start(Tag::Image {
            link_type,
            dest_url,
            title,
            id,
        }) => Event::Start(Tag::Image {
            link_type,
            dest_url: safe(dest_url),
            title,
            id,
        }),
        other => other,
    });
    let mut out = String::new();
    pulldown_cmark::html::push_html(&mut out, events);
    out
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
.tag { background: #eaf2f8; border-radius: .6rem; padding: 0 .45rem; font-size: .9em; text-decoration: none; }
#note { max-width: 60rem; }
"#;

fn page(title: &str, body: Markup) -> String {
    html! {
        (DOCTYPE)
        html lang="en" {
            head {
                meta charset="utf-8";
                title { (title) }
                meta name="viewport" content="width=device-width";
                style { (PreEscaped(STYLE)) }
                script src="/static/dashboard.js" {}
            }
            body { (body) }
        }
    }
    .into_string()
}

/// A run's tags, each a link to the runs that carry it.
fn tag_links(tags: &[String]) -> Markup {
    html! {
        @for t in tags {
            a.tag href={ "/?tag=" (encode_query(t)) } { (t) } " "
        }
    }
}

/// `text` as a query value (RFC 3986: what is not unreserved, escaped).
fn encode_query(text: &str) -> String {
    text.bytes()
        .map(|b| match b {
            b'A'..=b'Z' | b'a'..=b'z' | b'0'..=b'9' | b'-' | b'.' | b'_' | b'~' => {
                (b as char).to_string()
            }
            _ => format!("%{b:02X}"),
        })
        .collect()
}

/// `/login`: a form for a token (the operator's, or a reader's read-only
/// one), posted to this site, which opens a session and goes on to `next`
/// (a path of this site). `problem` says why the last try failed. It works
/// without JavaScript.
pub fn login_html(next: &str, problem: Option<&str>) -> String {
    let body = html! {
        h1 { "evoctf — log in" }
        p { "This coordinator's runs are private. Log in with the operator's token, or with a reader's read-only token ("
            code { "coordinator readers add NAME" } ")." }
        @if let Some(problem) = problem {
            p.bad #problem { (problem) }
        }
        form #login method="post" action="/login" {
            input type="hidden" name="next" value=(next);
            label { "token " input name="token" type="password" autocomplete="current-password" required autofocus; }
            button type="submit" { "log in" }
        }
    };
    page("evoctf — log in", body)
}

/// `/`: the runs (newest first; those with tag `tag` when it is given),
/// with status and progress, and a form to start one.
pub fn index_html(runs: &[RunCard], tag: Option<&str>, experiments: &[ExperimentLine]) -> String {
    let body = html! {
        h1 { "evoctf — evolving Capture the Flag controllers" }
        p #message {}
        @if !experiments.is_empty() {
            h2 { "Experiments" }
            table #experiments {
                tr { th { "experiment" } th { "name" } th { "runs" } th { "created" } }
                @for e in experiments {
                    tr {
                        td { a href={ "/experiments/" (e.id) } { (e.id) } }
                        td { (e.name) }
                        td { (e.finished) "/" (e.runs) " finished" }
                        td { (e.created_at) }
                    }
                }
            }
            h2 { "Runs" }
        }
        @if let Some(tag) = tag {
            p #filter { "Runs tagged " span.tag { (tag) } " · " a href="/" { "all runs" } }
        }
        p { button #compare disabled { "compare the runs ticked" } " (two to six)" }
        table #runs data-tag=[tag] {
            thead { tr { th {} th { "run" } th { "name" } th { "tags" } th { "status" } th { "progress" } th { "speed" } th {} } }
            tbody {
                @for r in runs {
                    tr data-run=(r.id) {
                        td { input.pick type="checkbox" value=(r.id); }
                        td { a href={ "/runs/" (r.id) } { (r.id) } }
                        td { (r.name) }
                        td.tags { (tag_links(&r.tags)) }
                        td class={ "status " (r.status) } { (r.status) }
                        td { progress max=(r.generations) value=(r.generations_done) {} " " (r.generations_done) "/" (r.generations) }
                        td.rate data-run=(r.id) {}
                        td {}
                    }
                }
            }
        }
        h2 { "New run" }
        form #create {
            label { "name " input name="name" value="my run"; }
            label { "seed " input name="seed" type="number" min="0" value="1"; }
            label { "population " input name="population" type="number" min="2" step="2" value="20"; }
            label { "generations " input name="generations" type="number" min="1" value="500"; }
            label { "world " input name="world" value="fig6" title="fig6, open"; }
            label { "token " input name="token" type="password" placeholder="if the server has one"; }
            button type="submit" { "start" }
        }
        p { small {
            "Every other field of the run configuration takes its default (the paper's experiment); POST the full JSON to "
            code { "/api/runs" } " for more."
        } }
        script { "initRuns();" }
    };
    page("evoctf — runs", body)
}

/// An experiment as the pages list it.
#[derive(Debug, Clone, PartialEq)]
pub struct ExperimentLine {
    pub id: i64,
    pub name: String,
    /// Its runs (created so far), and those finished.
    pub runs: u64,
    pub finished: u64,
    pub created_at: String,
}

/// A run of an arm, as the experiment page lists it.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmRun {
    pub id: i64,
    pub seed: u64,
    pub status: String,
    pub generations_done: u32,
    pub generations: u32,
}

/// One arm of an experiment, as its table shows it.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmLine {
    /// The sweep's settings (`key=value,…`; empty without a sweep).
    pub label: String,
    pub runs: Vec<ArmRun>,
    /// The mean over its seeds of the latest generation's best and mean
    /// fitness (`None` before any generation).
    pub best: Option<f64>,
    pub mean: Option<f64>,
    /// Each seed's latest absolute-fitness measurement, pooled.
    pub absolute: Option<Pooled>,
    /// Runs whose §V-C evaluation is in, and their evaluations pooled: in
    /// the runs' own world, and in the unseen worlds.
    pub evaluated: usize,
    pub own: Option<Pooled>,
    pub unseen: Option<Pooled>,
}

/// Games against the knowledge-based controller, pooled: the evolved
/// side's wins, losses and draws, its win rate and the rate's 95 % Wilson
/// interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pooled {
    pub wins: u32,
    pub losses: u32,
    pub draws: u32,
    pub win_rate: f64,
    pub ci95: [f64; 2],
}

/// A pooled tally's two cells: W / L / D, and the rate with its interval.
fn pooled_cells(p: Option<Pooled>) -> Markup {
    html! {
        @match p {
            Some(p) => {
                td { (p.wins) " / " (p.losses) " / " (p.draws) }
                td { (format!("{:.1} % ({:.1}–{:.1} %)", p.win_rate * 100.0, p.ci95[0] * 100.0, p.ci95[1] * 100.0)) }
            }
            None => { td {} td {} }
        }
    }
}

/// The charts of an experiment's page, each drawn already (`None`: nothing
/// to draw yet): every arm's best and mean fitness and games won per
/// generation (Fig. 5), absolute fitness, and Fig. 8.
#[derive(Debug, Default, Clone, Copy)]
pub struct ExperimentCharts<'a> {
    pub best: Option<&'a str>,
    pub mean: Option<&'a str>,
    pub wins: Option<&'a str>,
    pub absolute: Option<&'a str>,
    pub fig8: Option<&'a str>,
}

/// `/experiments/{id}`: every arm's Fig. 5 curves overlaid (the mean of its
/// seeds in the band of their spread), absolute fitness likewise, Fig. 8
/// as bars with the paper's beside them, and a table of the arms. The
/// charts are SVG drawn by this crate, put in as they are.
pub fn experiment_html(
    e: &ExperimentLine,
    spec_json: &str,
    arms: &[ArmLine],
    charts: &ExperimentCharts,
    seeds_shown: bool,
) -> String {
    let id = e.id;
    let chart = |svg: Option<&str>, what: &str| -> Markup {
        match svg {
            Some(svg) => html! { (PreEscaped(svg)) },
            None => html! { p { "No " (what) " yet." } },
        }
    };
    let body = html! {
        p { a href="/" { "← all runs" } }
        h1 { "Experiment " (id) ": " (e.name) }
        p #message {}
        p {
            (e.runs) " runs, " span #finished { (e.finished) } " finished; created " (e.created_at) ". "
            button #pause-all { "pause all" } " " button #resume-all { "resume all" } " "
            button.delete #delete-experiment data-name=(e.name) { "delete" } " · "
            a href={ "/api/experiments/" (id) "/export.json" } { "export (JSON)" } " · "
            a href={ "/api/experiments/" (id) "/export.csv" } { "generations (CSV)" } " · "
            @if seeds_shown {
                a href={ "/experiments/" (id) } { "hide the seeds" }
            } @else {
                a href={ "/experiments/" (id) "?seeds=1" } { "show every seed" }
            }
        }
        h2 { "Arms" }
        table #arms {
            tr {
                th { "arm" } th { "runs" } th { "generations" } th { "best fitness (mean of seeds)" }
                th { "mean fitness" } th { "latest absolute fitness, pooled: W / L / D" } th { "win rate (95 % interval)" }
                th { "evaluated" } th { "§V-C, own world: W / L / D" } th { "win rate" }
                th { "§V-C, unseen worlds: W / L / D" } th { "win rate" }
            }
            @for a in arms {
                tr {
                    td { @if a.label.is_empty() { "all runs" } @else { code { (a.label) } } }
                    td {
                        @for r in &a.runs {
                            a href={ "/runs/" (r.id) } title={ "seed " (r.seed) ", " (r.status) } class={ "status " (r.status) } { "seed " (r.seed) }
                            " "
                        }
                    }
                    td {
                        @let done = a.runs.iter().map(|r| r.generations_done).min().unwrap_or(0);
                        @let planned = a.runs.iter().map(|r| r.generations).max().unwrap_or(0);
                        (done) "/" (planned)
                    }
                    td { @if let Some(b) = a.best { (format!("{b:.3}")) } }
                    td { @if let Some(m) = a.mean { (format!("{m:.3}")) } }
                    (pooled_cells(a.absolute))
                    td { (a.evaluated) "/" (a.runs.len()) }
                    (pooled_cells(a.own))
                    (pooled_cells(a.unseen))
                }
            }
        }
        h2 { "Fitness (Fig. 5), every arm" }
        div.grid {
            div #best { (chart(charts.best, "generation")) }
            div #mean { (chart(charts.mean, "generation")) }
            div #wins { (chart(charts.wins, "generation")) }
        }
        h2 { "Absolute fitness" }
        p {
            "Each run's champion against the knowledge-based controller every few generations (the run's " code { "absolute_fitness" } "): the mean of the arm's seeds, bold, in the band of their spread"
            @if seeds_shown { ", and each seed, thin" }
            "."
        }
        div #absolute { (chart(charts.absolute, "measurement")) }
        h2 { "Against the knowledge-based controller (Fig. 8)" }
        p { "Each finished run's champion is measured by §V-C (the experiment's " code { "games" } " games from new places, half with each colour) in its own world and in the unseen worlds; the arm's runs pooled, with 95 % Wilson intervals, the paper's Fig. 8 beside them. Until an arm's evaluations are in, its runs' latest absolute-fitness measurements stand in." }
        div #fig8 { (chart(charts.fig8, "measurement")) }
        h2 { "What was asked for" }
        pre #spec { (spec_json) }
        script { (PreEscaped(format!("initExperiment({id});"))) }
    };
    page(&format!("evoctf — experiment {} ({})", e.id, e.name), body)
}

/// `/compare?runs=…`: two to six runs side by side: their Fig. 5 curves and
/// absolute fitness overlaid, and the keys of their configurations that
/// differ (`diff`: a key and its value in each run, in the runs' order).
pub fn compare_html(
    runs: &[(i64, String)],
    diff: &[(String, Vec<String>)],
    best_svg: Option<&str>,
    mean_svg: Option<&str>,
    absolute_svg: Option<&str>,
) -> String {
    let chart = |svg: Option<&str>, what: &str| -> Markup {
        match svg {
            Some(svg) => html! { (PreEscaped(svg)) },
            None => html! { p { "No " (what) " yet." } },
        }
    };
    let body = html! {
        p { a href="/" { "← all runs" } }
        h1 { "Runs compared" }
        p {
            @for (id, name) in runs {
                a href={ "/runs/" (id) } { "run " (id) } ": " (name) "; "
            }
        }
        h2 { "Where their configurations differ" }
        @if diff.is_empty() {
            p #diff { "Nowhere but their names: the same configuration." }
        } @else {
            table #diff {
                tr { th { "key" } @for (id, _) in runs { th { "run " (id) } } }
                @for (key, values) in diff {
                    tr { td { code { (key) } } @for v in values { td { code { (v) } } } }
                }
            }
        }
        h2 { "Fitness (Fig. 5)" }
        div.grid {
            div #best { (chart(best_svg, "generation")) }
            div #mean { (chart(mean_svg, "generation")) }
        }
        h2 { "Absolute fitness" }
        div #absolute { (chart(absolute_svg, "measurement")) }
    };
    page("evoctf — runs compared", body)
}

/// A rollback of a run, as the run page lists it: a quarantined worker's
/// results had fed generations `to`..`from`, which are played again.
#[derive(Debug, Clone)]
pub struct RollbackLine {
    pub from: u32,
    pub to: u32,
    pub worker: String,
    pub reason: String,
    pub at: String,
}

/// `/runs/{id}`: the paper's Fig. 5 as two charts, the champion's network
/// (Fig. 2) with its download links, the workers. The charts and the
/// network are SVG drawn by this crate, put in as they are.
pub fn run_html(
    run: &RunCard,
    fitness_svg: &str,
    wins_svg: &str,
    absolute_svg: &str,
    champion_svg: Option<&str>,
    rollbacks: &[RollbackLine],
) -> String {
    let action = if run.status == "paused" {
        "resume"
    } else {
        "pause"
    };
    // Only a running or paused run can be paused or resumed.
    let toggles = matches!(run.status.as_str(), "running" | "paused");
    let id = run.id;
    let body = html! {
        p { a href="/" { "← all runs" } }
        h1 { "Run " (id) ": " (run.name) }
        p #message {}
        p {
            "Status " span #status class={ "status " (run.status) } { (run.status) }
            span #run-error { @if let Some(e) = &run.error { " (" (e) ")" } }
            "; generation " span #done { (run.generations_done) } " of " (run.generations)
            "; population " (run.population) "; world " (run.world) ". "
            button #toggle hidden[!toggles] { (action) }
        }
        p #tags { "Tags: " (tag_links(&run.tags)) }
        div #note { (PreEscaped(note_html(&run.note))) }
        details #fork-run {
            summary { "fork this run" }
            form #fork-form {
                label { "from generation " input #fork-generation name="generation" type="number" min="0" value=(run.generations_done.saturating_sub(1)); }
                label { "changes to the configuration (JSON) " input #fork-config name="config" style="width: 30rem" placeholder=r#"{"mutation": {"weight_rate": 0.05}}"#; }
                button type="submit" { "fork" }
            }
        }
        details #annotate {
            summary { "edit tags and note" }
            form #annotate-form {
                label { "tags (comma-separated) " input #tags-input name="tags" style="width: 30rem" value=(run.tags.join(", ")); }
                br;
                textarea #note-input name="note" rows="8" cols="100" placeholder="a note, in markdown" { (run.note) }
                br;
                button type="submit" { "save" }
            }
        }
        @if let Some((from, g)) = run.forked_from {
            p #fork {
                "Forked from " a href={ "/runs/" (from) } { "run " (from) } " at generation " (g)
                @if g == 1 { ": generation 0 is that run's, inherited." }
                @else if g > 1 { ": generations 0–" (g - 1) " are that run's, inherited." }
                @else { " (its population at the start)." }
            }
        }
        p #game { "Game: " (run.game) "." }
        @if run.training.is_empty() {
            p #training { "Training: the paper's cycle (one opponent per individual, two reciprocal games)." }
        } @else {
            table #training {
                tr { th { "training option" } th { "in effect" } }
                @for (option, what) in &run.training {
                    tr { td { code { (option) } } td { (what) } }
                }
            }
        }
        @if !rollbacks.is_empty() {
            h2 { "Rollbacks" }
            p { "A worker quarantined for a false result had fed these generations; they were discarded and played again without it." }
            table #rollbacks {
                tr { th { "when" } th { "back from" } th { "to generation" } th { "worker" } th { "why" } }
                @for r in rollbacks {
                    tr { td { (r.at) } td { (r.from) " done" } td { (r.to) } td { code { (r.worker) } } td { (r.reason) } }
                }
            }
        }
        p #view {
            label { "smoothing " input #smooth type="range" min="1" max="101" step="2" value="1" style="width: 10rem"; }
            " " span #smooth-value { "off" }
            " · generations " input #from type="number" min="0" placeholder="first";
            " to " input #to type="number" min="0" placeholder="last";
            " " span #readout {}
        }
        div.grid {
            div #fitness { (PreEscaped(fitness_svg)) }
            div #wins { (PreEscaped(wins_svg)) }
        }
        h2 { "Champion" }
        p {
            "The fittest controller of the latest generation: "
            a href={ "/api/runs/" (id) "/champion" } { "genome JSON" } " · "
            a href={ "/api/runs/" (id) "/champion.bin" } { "compact (for a robot)" } " · "
            a href={ "/api/runs/" (id) "/champion.dot" } { "Graphviz" } " · "
            a href={ "/api/runs/" (id) "/generations.csv" } { "statistics as CSV" } " · "
            button #continue { "start a new run from this champion" }
        }
        div #network {
            @match champion_svg {
                Some(svg) => (PreEscaped(svg)),
                None => p { "No generation has finished yet." },
            }
        }
        h2 { "Absolute fitness" }
        p { "Every few generations the champion plays the knowledge-based controller (half the games with each colour, new places every game); the win rate with its 95 % interval." }
        div #absolute { (PreEscaped(absolute_svg)) }
        h2 { "The champion's games" }
        p { "The latest champion's two tournament games (as red, then as green), replayed: the maze with every robot's path (Fig. 6) and, for the champion's first robot, what its range sensor sees (Fig. 4b: one wedge per sector, as far as the nearest object, coloured by its class)." }
        p {
            label { "game " select #replay-index {
                option value="0" { "champion red" }
                option value="1" { "champion green" }
            } }
            " " button #replay-play { "play" } " "
            input #replay-tick type="range" min="0" max="0" value="0" style="width: 30rem";
            " " span #replay-info {}
        }
        div.grid {
            div #replay-arena { p { "No replay recorded yet." } }
            div #replay-sensor {}
        }
        h2 { "Workers" }
        div #workers {}
        script { (PreEscaped(format!("initRun({id});"))) }
    };
    page(&format!("evoctf — run {} ({})", run.id, run.name), body)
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
            game: arena::GameConfig::default().summary(),
            training,
            tags: vec!["sweep <1>".into()],
            note: String::new(),
            forked_from: Some((2, 40)),
            error: None,
        }
    }

    #[test]
    fn a_note_is_markdown_without_raw_html() {
        let html = note_html(
            "# Result\n\n*better* than [the paper](https://example.org/p.pdf)\n\n\
             <script>alert(1)</script>\n\n<img src=x onerror=alert(2)> \
             [click](javascript:alert(3)) ![x](data:text/html,boo) [run 2](/runs/2)",
        );
        assert!(html.contains("<h1>Result</h1>"), "{html}");
        assert!(html.contains("<em>better</em>"), "{html}");
        assert!(
            html.contains(r#"<a href="https://example.org/p.pdf">the paper</a>"#),
            "{html}"
        );
        assert!(html.contains(r#"<a href="/runs/2">run 2</a>"#), "{html}");
        assert!(
            html.contains("&lt;script&gt;alert(1)&lt;/script&gt;"),
            "{html}"
        );
        assert!(
            html.contains("&lt;img src=x onerror=alert(2)&gt;"),
            "{html}"
        );
        assert!(!html.contains("<script"), "{html}");
        assert!(!html.contains("<img src=\"x"), "{html}");
        assert!(!html.to_ascii_lowercase().contains("javascript:"), "{html}");
        assert!(!html.contains("data:"), "{html}");
    }

    #[test]
    fn a_run_paused_by_the_coordinator_says_why() {
        let mut paused = card(Vec::new());
        paused.status = "paused".into();
        paused.error = Some("paused: a close of run 3 would hold <300 MB>".into());
        let page = run_html(&paused, "", "", "", None, &[]);
        assert!(
            page.contains(r#"<span id="run-error"> (paused: a close of run 3 would hold &lt;300 MB&gt;)</span>"#),
            "{page}"
        );
        assert!(
            page.contains(r#"<button id="toggle">resume</button>"#),
            "{page}"
        );
    }

    #[test]
    fn a_finished_run_offers_no_pause_and_shows_its_tags() {
        let mut finished = card(Vec::new());
        finished.status = "finished".into();
        let page = run_html(&finished, "", "", "", None, &[]);
        assert!(
            page.contains(r#"<button id="toggle" hidden>pause</button>"#),
            "{page}"
        );
        assert!(
            page.contains(r#"<a class="tag" href="/?tag=sweep%20%3C1%3E">sweep &lt;1&gt;</a>"#),
            "{page}"
        );
        let running = run_html(&card(Vec::new()), "", "", "", None, &[]);
        assert!(
            running.contains(r#"Forked from <a href="/runs/2">run 2</a> at generation 40: generations 0–39 are that run's, inherited."#),
            "{running}"
        );
        assert!(
            running.contains(r#"<button id="toggle">pause</button>"#),
            "{running}"
        );
    }

    #[test]
    fn the_run_page_shows_the_training_options() {
        let paper = run_html(&card(Vec::new()), "", "", "", None, &[]);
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
            &[],
        );
        assert!(strong.contains("<td><code>training.opponents</code></td><td>6 opponents &lt;from&gt; the population</td>"), "{strong}");
        assert!(!strong.contains("the paper's cycle"));
    }
}
