//! The dashboard in a real browser: headless Chromium driven through
//! WebDriver (chromedriver, fantoccini). It opens a run's page, checks the
//! charts show every finished generation, waits for the next generation to
//! appear without a reload (server-sent events), plays the champion's
//! replay (with the sensor view), saves a screenshot, and starts a new run
//! from the champion with one click.
//!
//! Needs Debian's `chromium` and `chromium-driver` (`.ci/run` installs them),
//! so it is ignored by a plain `cargo test` and run by CI with `--ignored`
//! (README); run that way without a browser it fails, naming what is
//! missing — it never passes without having looked at the page.

use e2e::*;
use std::path::Path;
use std::time::{Duration, Instant};

const CONFIG: &str = r#"
name = "browser"
seed = 4
population = 6
generations = 400

[game]
max_ticks = 300
"#;

/// What the page shows, read in one script so it is self-consistent.
const READ_PAGE: &str = r##"
const done = Number(document.getElementById('done').textContent);
// The "best" series (plotters writes series as polylines in their colour).
const line = document.querySelector('#fitness svg polyline[stroke="#C0392B"]');
const points = line ? line.getAttribute('points').trim().split(/\s+/).length : 0;
// Series lines (legend swatches are two-point lines of the same colour).
const wins = [...document.querySelectorAll('#wins svg polyline[stroke="#C0392B"], #wins svg polyline[stroke="#27AE60"]')]
  .filter((l) => l.getAttribute('points').trim().split(/\s+/).length > 2).length;
const network = document.querySelectorAll('#network svg .neuron').length;
return [done, points, wins, network, document.getElementById('status').textContent];
"##;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "needs Debian's chromium and chromium-driver; CI runs it with --ignored"]
async fn the_run_page_draws_the_charts_and_updates_live() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("run.toml");
    std::fs::write(&config, CONFIG).unwrap();
    let ports = Ports::new();
    let log = dir.path().join("coordinator.log");
    let _coordinator = tokio::task::block_in_place(|| {
        start_coordinator(
            &dir.path().join("b.db"),
            &ports,
            &[
                "--run-config",
                config.to_str().unwrap(),
                "--local-workers",
                "1",
            ],
            &log,
        )
    });
    let (mut chromedriver, client) = browser(dir.path()).await;

    // Let a few generations finish, then open the page.
    tokio::task::block_in_place(|| {
        wait_for(Duration::from_secs(120), || {
            generations_done(ports.http, 1).is_some_and(|g| g >= 3)
        })
    });
    client
        .goto(&format!("http://127.0.0.1:{}/runs/1", ports.http))
        .await
        .unwrap();
    let read = || async {
        let v = client
            .execute(READ_PAGE, vec![])
            .await
            .expect("script runs");
        let a = v.as_array().cloned().unwrap_or_default();
        (
            a.first().and_then(|x| x.as_u64()).unwrap_or(0),
            a.get(1).and_then(|x| x.as_u64()).unwrap_or(0),
            a.get(2).and_then(|x| x.as_u64()).unwrap_or(0),
            a.get(3).and_then(|x| x.as_u64()).unwrap_or(0),
            a.get(4)
                .and_then(|x| x.as_str().map(String::from))
                .unwrap_or_default(),
        )
    };
    let (done, points, wins_lines, neurons, status) = read().await;
    assert_eq!(status, "running");
    assert!(done >= 3, "{done}");
    // One point per finished generation on the fitness chart; two lines on
    // the wins chart; the champion's network is drawn.
    assert_eq!(points, done, "the fitness chart has a point per generation");
    assert_eq!(wins_lines, 2, "games won and positive fitness");
    assert!(neurons >= 2, "the champion's network shows its neurons");

    // The next generation appears without a reload.
    let marker: serde_json::Value = client
        .execute(
            "window.__evoctf_marker = 42; return window.__evoctf_marker;",
            vec![],
        )
        .await
        .unwrap();
    assert_eq!(marker, 42);
    let deadline = Instant::now() + Duration::from_secs(20);
    let (later, later_points) = loop {
        let (d, p, ..) = read().await;
        if d > done && p == d {
            break (d, p);
        }
        assert!(
            Instant::now() < deadline,
            "no live update within 20 s (still at {d})"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    };
    let still: serde_json::Value = client
        .execute("return window.__evoctf_marker;", vec![])
        .await
        .unwrap();
    assert_eq!(still, 42, "the page was updated in place, not reloaded");
    assert!(later > done && later_points == later);

    // The hover readout: the generation under the pointer, read when the
    // pointer comes to it (the page does not load the run's history).
    let readout_by = Instant::now() + Duration::from_secs(10);
    let said = loop {
        let text: serde_json::Value = client
            .execute(
                "const chart = document.getElementById('fitness');
                 const box = chart.querySelector('svg').getBoundingClientRect();
                 chart.dispatchEvent(new MouseEvent('mousemove', {
                   clientX: box.left + box.width / 2, clientY: box.top + box.height / 2,
                   bubbles: true }));
                 return document.getElementById('readout').textContent;",
                vec![],
            )
            .await
            .unwrap();
        let text = text.as_str().unwrap_or_default().to_string();
        if text.starts_with("generation ") {
            break text;
        }
        assert!(
            Instant::now() < readout_by,
            "no readout within 10 s: {text:?}"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    };
    assert!(
        said.contains(": best ") && said.contains(" won, "),
        "{said}"
    );

    // Play the champion's game: the tick advances, the paths grow, the
    // sensor view is drawn.
    let replay_ready = Instant::now() + Duration::from_secs(20);
    loop {
        let ready: serde_json::Value = client
            .execute(
                "return document.querySelectorAll('#replay-arena svg .robot').length;",
                vec![],
            )
            .await
            .unwrap();
        if ready.as_u64().unwrap_or(0) == 6 {
            break;
        }
        assert!(Instant::now() < replay_ready, "no replay shown within 20 s");
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    // A later champion's game comes in on its replay event, in place.
    client
        .execute("window.__first_replay = viewer.replay; return 0;", vec![])
        .await
        .unwrap();
    let next_replay = Instant::now() + Duration::from_secs(20);
    loop {
        let changed: serde_json::Value = client
            .execute(
                "return viewer.replay !== window.__first_replay && window.__evoctf_marker === 42;",
                vec![],
            )
            .await
            .unwrap();
        if changed == serde_json::Value::Bool(true) {
            break;
        }
        assert!(
            Instant::now() < next_replay,
            "no newer replay shown within 20 s (the replay event)"
        );
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
    client
        .execute(
            "document.getElementById('replay-tick').value = 0; document.getElementById('replay-tick').oninput(); document.getElementById('replay-play').click(); return 0;",
            vec![],
        )
        .await
        .unwrap();
    // It plays: its tick moves on (looked at until it does, 10 s at most).
    let playing = Instant::now() + Duration::from_secs(10);
    let state = loop {
        let state: serde_json::Value = client
            .execute(
                "return [Number(document.getElementById('replay-tick').value), document.getElementById('replay-play').textContent, document.querySelectorAll('#replay-sensor svg .sector').length];",
                vec![],
            )
            .await
            .unwrap();
        if state[0].as_u64().unwrap_or(0) > 0 || Instant::now() > playing {
            break state;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    };
    let tick = state[0].as_u64().unwrap_or(0);
    assert!(tick > 0, "the replay plays: {state}");
    assert_eq!(
        state[2].as_u64(),
        Some(30),
        "the sensor view has a wedge per sector: {state}"
    );

    let png = client.screenshot().await.unwrap();
    let out = std::env::var_os("EVOCTF_SCREENSHOT_DIR")
        .map_or_else(
            || Path::new(env!("CARGO_TARGET_TMPDIR")).to_path_buf(),
            std::path::PathBuf::from,
        )
        .join("dashboard-run.png");
    std::fs::write(&out, &png).unwrap();
    eprintln!("screenshot: {}", out.display());
    assert!(png.len() > 10_000, "a real screenshot");
    // Start a new run from the champion with one click.
    client
        .execute(
            "document.getElementById('continue').click(); return 0;",
            vec![],
        )
        .await
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(20);
    while !client
        .current_url()
        .await
        .unwrap()
        .as_str()
        .ends_with("/runs/2")
    {
        assert!(Instant::now() < deadline, "the new run's page did not open");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let run2 = tokio::task::block_in_place(|| json(ports.http, "/api/runs/2"));
    let seeds = run2["config"]["seed_genomes"]
        .as_array()
        .cloned()
        .unwrap_or_default();
    assert_eq!(seeds.len(), 1, "{run2}");
    assert_eq!(seeds[0].as_str().map(str::len), Some(64));

    // Delete run 2 from the runs page: paused first, then its delete
    // button, confirmed.
    tokio::task::block_in_place(|| {
        let (status, body) = http(ports.http, "POST", "/api/runs/2/pause", None).unwrap();
        assert_eq!(status, 200, "{body}");
    });
    client
        .goto(&format!("http://127.0.0.1:{}/", ports.http))
        .await
        .unwrap();
    client
        .wait()
        .at_most(Duration::from_secs(20))
        .for_element(fantoccini::Locator::Css(
            r#"tr[data-run="2"] button.delete"#,
        ))
        .await
        .expect("a delete button for the paused run");
    // Confirmed, and clicked in the same script: the table is drawn again
    // as events arrive, so an element found earlier may be gone.
    client
        .execute(
            r#"window.confirm = () => true;
               document.querySelector('tr[data-run="2"] button.delete').click();
               return 0;"#,
            vec![],
        )
        .await
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(20);
    while tokio::task::block_in_place(|| http(ports.http, "GET", "/api/runs/2", None).map(|r| r.0))
        .ok()
        != Some(404)
    {
        if Instant::now() > deadline {
            let said = message(&client).await;
            panic!("run 2 was not deleted; the page says: {said:?}");
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    // The store answers 404 as soon as the delete commits; the page says so
    // when its own request's answer arrives, a moment later.
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let said = message(&client).await;
        if said.contains("run 2 deleted") {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "run 2 is deleted but the page does not say so: {said:?}"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    client.close().await.unwrap();
    chromedriver.kill();
}

/// Chromedriver and a WebDriver session of headless Chromium, its profile
/// in `dir`.
async fn browser(dir: &Path) -> (Proc, fantoccini::Client) {
    let (chromium, driver) = (
        Path::new("/usr/bin/chromium"),
        Path::new("/usr/bin/chromedriver"),
    );
    assert!(
        chromium.exists() && driver.exists(),
        "the browser test cannot run: /usr/bin/chromium or /usr/bin/chromedriver is missing (apt-get install chromium chromium-driver; .ci/run does)"
    );
    let driver_port = free_port();
    let chromedriver = Proc {
        child: std::process::Command::new(driver)
            .arg(format!("--port={driver_port}"))
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .expect("chromedriver starts"),
        name: "chromedriver".into(),
    };
    let profile = dir.join("profile");
    let caps: serde_json::Map<String, serde_json::Value> = serde_json::from_value(serde_json::json!({
        "goog:chromeOptions": {
            "binary": chromium,
            "args": [
                "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                "--disable-background-networking", "--disable-component-update", "--disable-sync",
                "--window-size=1400,2300", format!("--user-data-dir={}", profile.display()),
            ]
        }
    }))
    .unwrap();
    let url = format!("http://127.0.0.1:{driver_port}");
    let start = Instant::now();
    let client = loop {
        let mut builder = fantoccini::ClientBuilder::new(
            hyper_util::client::legacy::connect::HttpConnector::new(),
        );
        builder.capabilities(caps.clone());
        match builder.connect(&url).await {
            Ok(c) => break c,
            Err(e) if start.elapsed() < Duration::from_secs(30) => {
                let _ = e;
                tokio::time::sleep(Duration::from_millis(200)).await;
            }
            Err(e) => panic!("cannot start a WebDriver session: {e}"),
        }
    };

    (chromedriver, client)
}

/// What the page's message line says.
async fn message(client: &fantoccini::Client) -> String {
    client
        .find(fantoccini::Locator::Id("message"))
        .await
        .unwrap()
        .text()
        .await
        .unwrap()
}

/// An experiment of two arms × two seeds in the browser: its page overlays
/// the arms' curves (a band and a mean line an arm) and draws Fig. 8 with
/// the §V-C evaluations; two runs ticked on the runs page are compared
/// key by key; a tag given on a run's page filters the runs page. The
/// screenshots are kept (`EVOCTF_SCREENSHOT_DIR`, default the target's
/// temporary directory) as CI artefacts.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "needs Debian's chromium and chromium-driver; CI runs it with --ignored"]
async fn an_experiment_is_watched_compared_and_filtered_in_the_browser() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("sweep.toml");
    std::fs::write(
        &file,
        "name = \"sweep\"\nseeds = [1, 2]\nunseen = [\"open\"]\ngames = 6\n\
         [config]\npopulation = 4\ngenerations = 4\n[config.game]\nmax_ticks = 120\n\
         [config.absolute_fitness]\nevery = 2\ngames = 4\n\
         [sweep]\n\"mutation.weight_rate\" = [0.05, 0.2]\n",
    )
    .unwrap();
    let ports = Ports::new();
    let log = dir.path().join("coordinator.log");
    let _coordinator = tokio::task::block_in_place(|| {
        start_coordinator(
            &dir.path().join("e.db"),
            &ports,
            &[
                "--experiment",
                file.to_str().unwrap(),
                "--local-workers",
                "2",
            ],
            &log,
        )
    });
    let (mut chromedriver, client) = browser(dir.path()).await;
    let shots = std::env::var_os("EVOCTF_SCREENSHOT_DIR").map_or_else(
        || Path::new(env!("CARGO_TARGET_TMPDIR")).to_path_buf(),
        std::path::PathBuf::from,
    );
    // Every run evaluated.
    tokio::task::block_in_place(|| {
        wait_for(Duration::from_secs(180), || {
            let e = json(ports.http, "/api/experiments/1/export.json");
            let runs: Vec<serde_json::Value> = e["arms"]
                .as_array()
                .into_iter()
                .flatten()
                .flat_map(|a| a["runs"].as_array().cloned().unwrap_or_default())
                .collect();
            runs.len() == 4
                && runs
                    .iter()
                    .all(|r| r["evaluation"].as_array().is_some_and(|v| v.len() == 2))
        })
    });
    let base = format!("http://127.0.0.1:{}", ports.http);
    client.goto(&format!("{base}/experiments/1")).await.unwrap();
    let page = client
        .execute(
            r#"const count = (q) => document.querySelectorAll(q).length;
               const text = (id) => document.getElementById(id).textContent;
               return [count('#arms tr') - 1, count('#best svg polygon'), count('#best svg polyline'),
                       text('best'), text('fig8'), text('finished'), count('#wins svg polygon'),
                       count('#fig8 svg rect')];"#,
            vec![],
        )
        .await
        .unwrap();
    let get = |i: usize| page[i].clone();
    assert_eq!(get(0), 2, "a row an arm: {page}");
    assert!(get(1).as_u64().unwrap_or(0) >= 2, "a band an arm: {page}");
    assert!(
        get(2).as_u64().unwrap_or(0) >= 2,
        "a mean line an arm: {page}"
    );
    let legend = get(3).as_str().unwrap_or_default().to_string();
    assert!(
        legend.contains("mutation.weight_rate=0.05 (mean of 2 seeds")
            && legend.contains("mutation.weight_rate=0.2 (mean of 2 seeds"),
        "{legend}"
    );
    let fig8 = get(4).as_str().unwrap_or_default().to_string();
    assert!(
        fig8.contains("Nelson et al. 2003") && fig8.contains("mutation.weight_rate=0.2, unseen"),
        "{fig8}"
    );
    assert_eq!(get(5), "4");
    assert!(
        get(6).as_u64().unwrap_or(0) >= 2,
        "games won: a band an arm: {page}"
    );
    // Fig. 8: three bars (evolved wins, KB wins, draws) for each of five
    // groups (the paper's; each arm in its own world and unseen), beside
    // the legend's swatches and the background.
    assert!(get(7).as_u64().unwrap_or(0) >= 15, "Fig. 8's bars: {page}");
    let png = client.screenshot().await.unwrap();
    assert!(png.len() > 10_000, "a real screenshot");
    std::fs::write(shots.join("dashboard-experiment.png"), &png).unwrap();

    // A tag given on a run's page: the run page shows it, and its link
    // opens the runs page filtered by it.
    client.goto(&format!("{base}/runs/3")).await.unwrap();
    client
        .execute(
            r#"document.getElementById('tags-input').value = 'picked, sweep';
               document.getElementById('note-input').value = 'The **best** arm.';
               document.getElementById('annotate-form').requestSubmit();
               return 0;"#,
            vec![],
        )
        .await
        .unwrap();
    let tag = client
        .wait()
        .at_most(Duration::from_secs(20))
        .for_element(fantoccini::Locator::Css(
            r#"#tags a.tag[href="/?tag=picked"]"#,
        ))
        .await
        .expect("the run page shows the tag after saving");
    let note = client
        .find(fantoccini::Locator::Css("#note strong"))
        .await
        .expect("the note is rendered")
        .text()
        .await
        .unwrap();
    assert_eq!(note, "best");
    tag.click().await.unwrap();
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let rows = client
            .execute(
                r#"return [...document.querySelectorAll('#runs tbody tr')].map((r) => Number(r.dataset.run));"#,
                vec![],
            )
            .await
            .unwrap();
        if rows == serde_json::json!([3]) {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "the runs page filtered by the tag shows {rows}"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }

    // A run forked from its page: the fork opens, says where it came from,
    // and its inherited generations are there at once.
    client.goto(&format!("{base}/runs/1")).await.unwrap();
    client
        .execute(
            r#"document.getElementById('fork-generation').value = '2';
               document.getElementById('fork-config').value = '{"generations": 6}';
               document.getElementById('fork-form').requestSubmit();
               return 0;"#,
            vec![],
        )
        .await
        .unwrap();
    let forked = client
        .wait()
        .at_most(Duration::from_secs(20))
        .for_element(fantoccini::Locator::Id("fork"))
        .await
        .expect("the fork's page says where it came from")
        .text()
        .await
        .unwrap();
    assert!(
        forked.contains("Forked from run 1 at generation 2"),
        "{forked}"
    );
    let url = client.current_url().await.unwrap();
    let fork_id: u32 = url.path().trim_start_matches("/runs/").parse().unwrap();
    let inherited = tokio::task::block_in_place(|| {
        items(ports.http, &format!("/api/runs/{fork_id}/generations"))
    });
    assert!(inherited.len() >= 2, "{inherited:?}");

    // Two runs ticked on the runs page, compared.
    client.goto(&format!("{base}/")).await.unwrap();
    client
        .wait()
        .at_most(Duration::from_secs(20))
        .for_element(fantoccini::Locator::Css(r#"tr[data-run="2"] input.pick"#))
        .await
        .unwrap();
    client
        .execute(
            r#"for (const id of [1, 3]) document.querySelector(`tr[data-run="${id}"] input.pick`).click();
               document.getElementById('compare').click();
               return 0;"#,
            vec![],
        )
        .await
        .unwrap();
    let diff = client
        .wait()
        .at_most(Duration::from_secs(20))
        .for_element(fantoccini::Locator::Css("table#diff"))
        .await
        .expect("the comparison names where the runs differ")
        .text()
        .await
        .unwrap();
    assert!(
        diff.contains("mutation.weight_rate") && diff.contains("0.05") && diff.contains("0.2"),
        "{diff}"
    );
    assert!(!diff.contains("population"), "the same in both: {diff}");
    assert!(
        client
            .current_url()
            .await
            .unwrap()
            .as_str()
            .ends_with("/compare?runs=1,3")
    );
    let png = client.screenshot().await.unwrap();
    std::fs::write(shots.join("dashboard-compare.png"), &png).unwrap();

    // The experiment deleted from its page: it asks first, and a dismissed
    // question deletes nothing; an accepted one deletes it with its runs.
    let runs_of = || {
        tokio::task::block_in_place(|| items(ports.http, "/api/runs"))
            .iter()
            // The experiment's runs were made first: 1 to 4 (the fork is
            // not one of them).
            .filter(|r| r["id"].as_u64().is_some_and(|id| id <= 4))
            .count()
    };
    assert_eq!(runs_of(), 4);
    client.goto(&format!("{base}/experiments/1")).await.unwrap();
    let delete = fantoccini::Locator::Id("delete-experiment");
    client.find(delete).await.unwrap().click().await.unwrap();
    client
        .dismiss_alert()
        .await
        .expect("a question before deleting");
    tokio::time::sleep(Duration::from_millis(500)).await;
    assert_eq!(runs_of(), 4, "dismissed: nothing deleted");
    client.find(delete).await.unwrap().click().await.unwrap();
    client
        .accept_alert()
        .await
        .expect("a question before deleting");
    let deadline = Instant::now() + Duration::from_secs(20);
    while runs_of() > 0 {
        assert!(
            Instant::now() < deadline,
            "the experiment's runs are deleted"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let left = tokio::task::block_in_place(|| items(ports.http, "/api/experiments"));
    assert!(left.is_empty(), "{left:?}");
    client.close().await.unwrap();
    chromedriver.kill();
}
