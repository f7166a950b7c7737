//! The REST API through `tower::ServiceExt::oneshot`: no socket, a real
//! store in a temporary directory.

mod common;
use common::operations;

use axum::body::Body;
use axum::http::{Request, StatusCode};
use coordinator::http::{AppState, router};
use coordinator::service::Coordinator;
use coordinator::store::Store;
use http_body_util::BodyExt;
use serde_json::{Value, json};
use std::time::Duration;
use tower::ServiceExt;

async fn app(token: Option<&str>) -> (axum::Router, tempfile::TempDir) {
    let dir = tempfile::tempdir().unwrap();
    let store = Store::open(&dir.path().join("api.db")).await.unwrap();
    let coordinator = Coordinator::load(store, Duration::from_secs(30))
        .await
        .unwrap();
    (
        router(AppState::new(coordinator, token.map(String::from))),
        dir,
    )
}

async fn call(
    app: &axum::Router,
    method: &str,
    uri: &str,
    body: Option<&str>,
) -> (StatusCode, Value) {
    let req = Request::builder()
        .method(method)
        .uri(uri)
        .header("content-type", "application/json")
        .body(body.map_or_else(Body::empty, |b| Body::from(b.to_string())))
        .unwrap();
    let res = app.clone().oneshot(req).await.unwrap();
    let status = res.status();
    let bytes = res.into_body().collect().await.unwrap().to_bytes();
    let value = serde_json::from_slice(&bytes)
        .unwrap_or(Value::String(String::from_utf8_lossy(&bytes).into()));
    (status, value)
}

fn error(v: &Value) -> (&str, &str) {
    (
        v["error"]["code"].as_str().unwrap_or(""),
        v["error"]["message"].as_str().unwrap_or(""),
    )
}

#[tokio::test]
async fn bad_run_configurations_are_rejected_naming_the_field() {
    let (app, _dir) = app(None).await;
    for (body, field) in [
        (r#"{"populaton": 6}"#, "populaton"),
        (r#"{"population": 7}"#, "population"),
        (r#"{"population": "six"}"#, "population"),
        (r#"{"game": {"sensor_sectors": 40}}"#, "game.sensor_sectors"),
        (r#"{"game": {"colour": "red"}}"#, "colour"),
        (
            r#"{"mutation": {"weight_rate": -1}}"#,
            "mutation.weight_rate",
        ),
        (r#"{"world": "moon"}"#, "world"),
        (r#"{"generations": 0}"#, "generations"),
        (r#"{"fitness": {"alpha": 1e9}}"#, "fitness.alpha"),
        (r#"{"population": 6"#, "JSON"),
        (r#"[1, 2]"#, "run configuration"),
    ] {
        let (status, v) = call(&app, "POST", "/api/runs", Some(body)).await;
        assert_eq!(status, StatusCode::BAD_REQUEST, "{body}: {v}");
        let (code, message) = error(&v);
        assert_eq!(code, "invalid_request");
        assert!(
            message.contains(field),
            "{body}: {message:?} should name {field}"
        );
    }
    // Nothing was stored.
    let (status, v) = call(&app, "GET", "/api/runs", None).await;
    assert_eq!(
        (status, v),
        (
            StatusCode::OK,
            json!({"items": [], "total": 0, "next": null})
        )
    );
}

#[tokio::test]
async fn runs_are_created_listed_paused_and_resumed() {
    let (app, _dir) = app(None).await;
    let (status, run) = call(
        &app,
        "POST",
        "/api/runs",
        Some(r#"{"name": "t", "population": 4, "generations": 2}"#),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED, "{run}");
    assert_eq!(run["id"], 1);
    assert_eq!(run["status"], "running");
    assert_eq!(run["generations_done"], 0);
    assert_eq!(run["config"]["population"], 4);
    assert_eq!(
        run["config"]["game"]["sensor_sectors"], 30,
        "defaults are filled in"
    );
    let (_, list) = call(&app, "GET", "/api/runs", None).await;
    assert_eq!(list["items"].as_array().unwrap().len(), 1);
    assert_eq!(list["total"], 1);
    let (status, paused) = call(&app, "POST", "/api/runs/1/pause", None).await;
    assert_eq!(
        (status, paused["status"].as_str()),
        (StatusCode::OK, Some("paused"))
    );
    let (_, resumed) = call(&app, "POST", "/api/runs/1/resume", None).await;
    assert_eq!(resumed["status"], "running");
    let (status, gens) = call(&app, "GET", "/api/runs/1/generations", None).await;
    assert_eq!(
        (status, gens),
        (
            StatusCode::OK,
            json!({"items": [], "total": 0, "next": null})
        )
    );
    // No generation finished yet: no champion.
    let (status, v) = call(&app, "GET", "/api/runs/1/champion", None).await;
    assert_eq!(status, StatusCode::NOT_FOUND, "{v}");
    let (status, v) = call(&app, "GET", "/api/runs/1/champion?generation=x", None).await;
    assert_eq!(status, StatusCode::BAD_REQUEST, "{v}");
}

#[tokio::test]
async fn unknown_ids_and_paths_are_404_with_the_error_shape() {
    let (app, _dir) = app(None).await;
    for uri in [
        "/api/runs/999",
        "/api/runs/abc",
        "/api/runs/999/generations",
        "/api/runs/0/champion",
        "/api/nope",
        "/api/genomes/123",
    ] {
        let (status, v) = call(&app, "GET", uri, None).await;
        assert_eq!(status, StatusCode::NOT_FOUND, "{uri}: {v}");
        assert_eq!(error(&v).0, "not_found", "{uri}");
    }
    let (status, v) = call(&app, "POST", "/api/runs/999/pause", None).await;
    assert_eq!(status, StatusCode::NOT_FOUND, "{v}");
    // A path that does not decode is the same JSON error, not plain text.
    for uri in ["/api/genomes/%00%ff", "/api/runs/%ff/generations"] {
        let (status, v) = call(&app, "GET", uri, None).await;
        assert_eq!(status, StatusCode::BAD_REQUEST, "{uri}: {v}");
        assert_eq!(error(&v).0, "invalid_request", "{uri}");
        assert!(error(&v).1.starts_with("path:"), "{uri}: {v}");
    }
    let (status, v) = call(&app, "GET", "/healthz", None).await;
    assert_eq!((status, v["status"].as_str()), (StatusCode::OK, Some("ok")));
}

#[tokio::test]
async fn oversized_bodies_are_refused() {
    let (app, _dir) = app(None).await;
    let huge = format!(
        r#"{{"name": "{}"}}"#,
        "x".repeat(coordinator::http::MAX_BODY_BYTES + 10)
    );
    let (status, v) = call(&app, "POST", "/api/runs", Some(&huge)).await;
    assert!(status.is_client_error(), "{status}");
    assert!(v["error"]["code"].is_string(), "{v}");
}

#[tokio::test]
async fn a_token_guards_the_mutating_endpoints() {
    let (app, _dir) = app(Some("t0k")).await;
    let (status, v) = call(&app, "POST", "/api/runs", Some("{}")).await;
    assert_eq!(
        (status, error(&v).0),
        (StatusCode::UNAUTHORIZED, "unauthorized")
    );
    let req = Request::builder()
        .method("POST")
        .uri("/api/runs")
        .header("content-type", "application/json")
        .header("authorization", "Bearer t0k")
        .body(Body::from(r#"{"population": 4, "generations": 1}"#))
        .unwrap();
    assert_eq!(
        app.clone().oneshot(req).await.unwrap().status(),
        StatusCode::CREATED
    );
    // Tagging, noting and extending a run are changes too.
    let (status, v) = call(&app, "PATCH", "/api/runs/1", Some(r#"{"tags": ["x"]}"#)).await;
    assert_eq!(
        (status, error(&v).0),
        (StatusCode::UNAUTHORIZED, "unauthorized")
    );
    // Reading stays open.
    assert_eq!(call(&app, "GET", "/api/runs", None).await.0, StatusCode::OK);
}

async fn raw(app: &axum::Router, uri: &str) -> (StatusCode, String, String) {
    let req = Request::builder().uri(uri).body(Body::empty()).unwrap();
    let res = app.clone().oneshot(req).await.unwrap();
    let status = res.status();
    let kind = res
        .headers()
        .get("content-type")
        .map(|v| v.to_str().unwrap_or("").to_string())
        .unwrap_or_default();
    let bytes = res.into_body().collect().await.unwrap().to_bytes();
    (status, kind, String::from_utf8_lossy(&bytes).into())
}

#[tokio::test]
async fn dashboard_pages_charts_exports_and_metrics() {
    let (app, _dir) = app(None).await;
    let (status, _) = call(
        &app,
        "POST",
        "/api/runs",
        Some(r#"{"name": "<b>x</b>", "population": 4, "generations": 2}"#),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED);
    let (status, kind, page) = raw(&app, "/").await;
    assert_eq!(status, StatusCode::OK);
    assert!(kind.starts_with("text/html"), "{kind}");
    assert!(
        page.contains("/runs/1") && page.contains("&lt;b&gt;x&lt;/b&gt;"),
        "names are escaped"
    );
    let (status, _, page) = raw(&app, "/runs/1").await;
    assert_eq!(status, StatusCode::OK);
    assert!(page.contains("Fitness per generation") && page.contains("Wins per generation"));
    assert!(page.contains("No generation has finished yet"));
    assert_eq!(raw(&app, "/runs/77").await.0, StatusCode::NOT_FOUND);
    let (status, kind, chart) = raw(&app, "/api/runs/1/charts/fitness.svg").await;
    assert_eq!((status, kind.as_str()), (StatusCode::OK, "image/svg+xml"));
    assert!(chart.starts_with("<svg"));
    assert_eq!(
        raw(&app, "/api/runs/1/charts/wins.svg").await.0,
        StatusCode::OK
    );
    // No champion before the first generation closes.
    assert_eq!(
        raw(&app, "/api/runs/1/champion.svg").await.0,
        StatusCode::NOT_FOUND
    );
    assert_eq!(
        raw(&app, "/api/runs/1/champion.dot").await.0,
        StatusCode::NOT_FOUND
    );
    let (status, kind, body) = raw(&app, "/api/runs/1/champion.bin").await;
    assert_eq!(
        (status, kind.as_str()),
        (StatusCode::NOT_FOUND, "application/json")
    );
    assert!(body.contains("has not finished a generation yet"), "{body}");
    for form in ["champion.bin", "champion.dot", "champion.svg"] {
        let (status, _, body) = raw(&app, &format!("/api/runs/1/{form}?generation=-1")).await;
        assert_eq!(status, StatusCode::BAD_REQUEST, "{form}: {body}");
        assert!(body.contains("generation"), "{form}: {body}");
    }
    let (status, kind, csv) = raw(&app, "/api/runs/1/generations.csv").await;
    assert_eq!((status, kind.as_str()), (StatusCode::OK, "text/csv"));
    assert_eq!(
        csv,
        "generation,best,mean,poorest,wins,positive,threshold,champion,duration_ms\n"
    );
    // The charts seen smoothed and over a range of generations; a view
    // out of bounds is refused, naming what.
    let (status, kind, svg) =
        raw(&app, "/api/runs/1/charts/fitness.svg?smooth=5&from=0&to=40").await;
    assert_eq!((status, kind.as_str()), (StatusCode::OK, "image/svg+xml"));
    assert!(svg.contains("moving average of 5"), "{svg}");
    let (status, _, svg) = raw(&app, "/api/runs/1/charts/wins.svg?smooth=3").await;
    assert_eq!(status, StatusCode::OK);
    assert!(svg.contains("moving average of 3"), "{svg}");
    for (uri, names) in [
        ("/api/runs/1/charts/fitness.svg?smooth=0", "smooth"),
        ("/api/runs/1/charts/wins.svg?smooth=1001", "smooth"),
        ("/api/runs/1/charts/fitness.svg?to=2000000", "to"),
        ("/api/runs/1/charts/fitness.svg?zoom=2", "zoom"),
    ] {
        let (status, _, body) = raw(&app, uri).await;
        assert_eq!(status, StatusCode::BAD_REQUEST, "{uri}: {body}");
        assert!(body.contains(names), "{uri}: {body}");
    }
    let (status, _, js) = raw(&app, "/static/dashboard.js").await;
    assert_eq!(status, StatusCode::OK);
    assert!(js.contains("EventSource"));
    let (status, _, metrics) = raw(&app, "/metrics").await;
    assert_eq!(status, StatusCode::OK);
    for (name, kind) in [
        ("evoctf_results_total", "counter"),
        ("evoctf_leases_outstanding", "gauge"),
        ("evoctf_results_unstored", "gauge"),
        ("evoctf_workers_connected", "gauge"),
        ("evoctf_generation_duration_seconds", "histogram"),
        ("evoctf_report_duration_seconds", "histogram"),
        ("evoctf_run_generations_done", "gauge"),
        ("evoctf_build_info", "gauge"),
        ("process_resident_memory_bytes", "gauge"),
        ("process_open_fds", "gauge"),
    ] {
        assert!(
            metrics.contains(&format!("# TYPE {name} {kind}\n")),
            "{name}: {metrics}"
        );
    }
    for sample in [
        r#"evoctf_results_total{outcome="accepted"} 0"#,
        r#"evoctf_results_total{outcome="disagreed"} 0"#,
        r#"evoctf_generation_duration_seconds_bucket{le="+Inf"} 0"#,
        "evoctf_generation_duration_seconds_count 0",
        r#"evoctf_report_duration_seconds_bucket{le="0.1"} 0"#,
        "evoctf_report_duration_seconds_count 0",
    ] {
        assert!(metrics.lines().any(|l| l == sample), "{sample}: {metrics}");
    }
    // A running run's series, labelled by run; nothing pre-computed.
    assert!(
        metrics.contains("evoctf_run_generations_done{run=\"1\"} 0\n"),
        "{metrics}"
    );
    assert!(metrics.contains(&format!(
        "evoctf_build_info{{version=\"{}\",engine=\"{}\",protocol=\"{}\"}} 1\n",
        proto::RELEASE,
        neural::Engine::FOR_NEW_RUNS.number(),
        proto::PROTOCOL
    )));
    for gone in ["_per_second", "_mean ", "evoctf_games_total"] {
        assert!(!metrics.contains(gone), "{gone}: {metrics}");
    }
    let (status, v) = call(&app, "GET", "/api/workers", None).await;
    assert_eq!((status, v["connected"].as_u64()), (StatusCode::OK, Some(0)));
}

#[tokio::test]
async fn imported_genomes_seed_new_runs() {
    use rand::SeedableRng;
    let (app, _dir) = app(None).await;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
    let genome = neural::random_genome(150, 2, &neural::InitConfig::default(), &mut rng).unwrap();
    let (status, v) = call(&app, "POST", "/api/genomes", Some(&genome.to_json())).await;
    assert_eq!(status, StatusCode::CREATED, "{v}");
    let id = v["id"].as_str().unwrap().to_string();
    assert_eq!(id.len(), 64);
    // Reading it back gives the same genome.
    let (status, kind, body) = raw(&app, &format!("/api/genomes/{id}")).await;
    assert_eq!(
        (status, kind.as_str()),
        (StatusCode::OK, "application/json")
    );
    assert_eq!(neural::Genome::from_json(&body).unwrap(), genome);
    // A run seeded with it has it in slot 0.
    let config = format!(r#"{{"population": 4, "generations": 2, "seed_genomes": ["{id}"]}}"#);
    let (status, run) = call(&app, "POST", "/api/runs", Some(&config)).await;
    assert_eq!(status, StatusCode::CREATED, "{run}");
    let (_, games) = call(&app, "GET", "/api/runs/1/games?generation=0", None).await;
    let slot0 = games["items"]
        .as_array()
        .unwrap()
        .iter()
        .find(|g| g["slot"] == 0 && g["leg"] == 0)
        .unwrap();
    assert_eq!(slot0["red"].as_str(), Some(id.as_str()));

    // Bad imports and bad seeds are 400s naming the problem; nothing is stored.
    let (status, v) = call(
        &app,
        "POST",
        "/api/genomes",
        Some(r#"{"format": "evoctf-genome/1"}"#),
    )
    .await;
    assert_eq!(status, StatusCode::BAD_REQUEST);
    assert!(error(&v).1.contains("missing field `inputs`"), "{v}");
    let small = neural::random_genome(35, 2, &neural::InitConfig::default(), &mut rng).unwrap();
    let (_, v) = call(&app, "POST", "/api/genomes", Some(&small.to_json())).await;
    let small_id = v["id"].as_str().unwrap().to_string();
    for (seeds, want) in [
        (
            format!(r#"["{}"]"#, "0".repeat(64)),
            "seed_genomes[0]: no genome",
        ),
        (format!(r#"["{small_id}"]"#), "35 inputs"),
        (r#"["zz"]"#.to_string(), "seed_genomes[0]"),
        (
            format!(r#"["{id}", "{id}", "{id}", "{id}", "{id}"]"#),
            "5 genomes for a population of 4",
        ),
    ] {
        let body = format!(r#"{{"population": 4, "seed_genomes": {seeds}}}"#);
        let (status, v) = call(&app, "POST", "/api/runs", Some(&body)).await;
        assert_eq!(status, StatusCode::BAD_REQUEST, "{body}: {v}");
        assert!(error(&v).1.contains(want), "{body}: {v}");
    }
    let (_, runs) = call(&app, "GET", "/api/runs", None).await;
    assert_eq!(runs["total"], 1);
}

#[tokio::test]
async fn the_openapi_document_lists_only_real_endpoints_and_pages_are_checked() {
    let (app, _dir) = app(None).await;
    let (status, doc) = call(&app, "GET", "/api/openapi.json", None).await;
    assert_eq!(status, StatusCode::OK);
    let paths = doc["paths"].as_object().unwrap();
    assert!(paths.len() >= 20);
    // Every documented path is routed: our handlers answer (maybe 404 for an
    // unknown run, but never the router's "no such endpoint").
    for (path, ops) in paths {
        let uri = path.replace("{id}", "1").replace("{hash}", &"0".repeat(64));
        for method in ops.as_object().unwrap().keys() {
            if path == "/api/events" {
                continue; // a stream that does not end
            }
            let (_, v) = call(
                &app,
                &method.to_uppercase(),
                &uri,
                if method == "post" { Some("{}") } else { None },
            )
            .await;
            assert_ne!(v["error"]["message"], "no such endpoint", "{method} {path}");
        }
    }
    // Every route is documented, but the HTML pages and their script: the
    // API's routes are registered only with their operation
    // (`OpenApiRouter::routes`), so the only plain `.route(` calls are the
    // pages' (read from the router's source: axum cannot list its routes).
    let source = include_str!("../src/http/mod.rs");
    let plain: Vec<&str> = source
        .split(".route(\"")
        .skip(1)
        .map(|rest| rest.split('"').next().unwrap())
        .collect();
    assert_eq!(
        plain,
        [
            "/",
            "/runs/{id}",
            "/experiments/{id}",
            "/compare",
            "/static/dashboard.js",
            "/login",
            "/logout"
        ]
    );
    let registered = source.matches(".routes(routes!(").count();
    assert_eq!(
        registered,
        paths.len(),
        "one registration a documented path"
    );
    // Every operation has an id of its own.
    let mut ids: Vec<&str> = paths
        .values()
        .flat_map(|ops| ops.as_object().unwrap().values())
        .map(|op| op["operationId"].as_str().unwrap())
        .collect();
    let all = ids.len();
    ids.sort();
    ids.dedup();
    assert_eq!(ids.len(), all, "{ids:?}");
    // Every endpoint the README names is one the document has.
    let readme = include_str!("../../README.md");
    let mut named = std::collections::BTreeSet::new();
    for span in readme.split('`').skip(1).step_by(2) {
        // In a table a `|` inside code is written `\|`.
        let span = span.replace("\\|", "|");
        let inline = !span.contains('\n');
        let Some(at) = span
            .find("/api/")
            .or(span.find("/healthz"))
            .or(span.find("/metrics"))
            .filter(|_| inline)
        else {
            continue;
        };
        let path = span[at..].split(['[', '?', ' ', ',']).next().unwrap();
        let (base, last) = path.rsplit_once('/').unwrap();
        for last in last.split('|') {
            let path = format!("{base}/{last}");
            assert!(
                paths.contains_key(&path),
                "the README names {path} (in `{span}`), which the API does not have"
            );
            named.insert(path);
        }
    }
    // And the README names every one.
    let documented: std::collections::BTreeSet<String> = paths.keys().cloned().collect();
    assert_eq!(
        named, documented,
        "the README's endpoints and the document's"
    );
    // Pagination.
    for _ in 0..3 {
        call(
            &app,
            "POST",
            "/api/runs",
            Some(r#"{"population": 4, "generations": 1}"#),
        )
        .await;
    }
    let (_, runs) = call(&app, "GET", "/api/runs?limit=2&offset=1", None).await;
    let ids: Vec<i64> = runs["items"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["id"].as_i64().unwrap())
        .collect();
    assert_eq!(ids.len(), 2);
    assert!(ids[0] > ids[1], "newest first");
    let total = runs["total"].as_u64().unwrap();
    assert!(total >= 4, "{runs}");
    let next = (total > 3).then(|| "/api/runs?limit=2&offset=3".to_string());
    assert_eq!(runs["next"].as_str().map(String::from), next);
    for bad in [
        "/api/runs?limit=0",
        "/api/runs?limit=20000",
        "/api/runs?limit=x",
        "/api/runs?colour=red",
    ] {
        let (status, v) = call(&app, "GET", bad, None).await;
        assert_eq!(status, StatusCode::BAD_REQUEST, "{bad}: {v}");
    }
}

/// `DELETE /api/runs/{id}`: refused while the run runs, then everything of
/// it goes, except the genomes another run uses or a user imported.
#[tokio::test]
async fn runs_are_deleted_and_shared_genomes_kept() {
    use rand::SeedableRng;
    let (app, _dir) = app(None).await;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
    let imported = neural::random_genome(150, 2, &neural::InitConfig::default(), &mut rng).unwrap();
    let (_, v) = call(&app, "POST", "/api/genomes", Some(&imported.to_json())).await;
    let imported = v["id"].as_str().unwrap().to_string();
    let config = format!(
        r#"{{"name": "a", "population": 4, "generations": 2, "seed_genomes": ["{imported}"]}}"#
    );
    let (status, _) = call(&app, "POST", "/api/runs", Some(&config)).await;
    assert_eq!(status, StatusCode::CREATED);
    let members = |games: &Value| -> Vec<String> {
        let mut m: Vec<String> = games["items"]
            .as_array()
            .unwrap()
            .iter()
            .flat_map(|g| {
                [
                    g["red"].as_str().unwrap().to_string(),
                    g["green"].as_str().unwrap().to_string(),
                ]
            })
            .collect();
        m.sort();
        m.dedup();
        m
    };
    let (_, games) = call(&app, "GET", "/api/runs/1/games?generation=0", None).await;
    let of_a = members(&games);
    assert_eq!(of_a.len(), 4);
    // Run 2 is seeded with one of run 1's random genomes.
    let shared = of_a.iter().find(|h| **h != imported).unwrap().clone();
    let config = format!(
        r#"{{"name": "b", "seed": 7, "population": 4, "generations": 2, "seed_genomes": ["{shared}"]}}"#
    );
    let (status, _) = call(&app, "POST", "/api/runs", Some(&config)).await;
    assert_eq!(status, StatusCode::CREATED);

    let (status, v) = call(&app, "DELETE", "/api/runs/1", None).await;
    assert_eq!(status, StatusCode::CONFLICT, "{v}");
    assert!(error(&v).1.contains("pause it first"), "{v}");
    let (status, _) = call(&app, "POST", "/api/runs/1/pause", None).await;
    assert_eq!(status, StatusCode::OK);
    let (status, v) = call(&app, "DELETE", "/api/runs/1", None).await;
    assert_eq!(status, StatusCode::OK, "{v}");
    assert_eq!(v["deleted"], 1);
    assert_eq!(v["games"], 8, "P = 4, two games each");
    assert_eq!(
        v["genomes"], 2,
        "4 members, less the imported one and the shared one"
    );

    let (status, _) = call(&app, "GET", "/api/runs/1", None).await;
    assert_eq!(status, StatusCode::NOT_FOUND);
    let (status, _) = call(&app, "GET", "/api/runs/1/games?generation=0", None).await;
    assert_eq!(status, StatusCode::NOT_FOUND);
    for hash in &of_a {
        let (status, _, _) = raw(&app, &format!("/api/genomes/{hash}")).await;
        let kept = *hash == imported || *hash == shared;
        assert_eq!(status == StatusCode::OK, kept, "genome {hash}");
    }
    // The other run is untouched, and so is its list entry.
    let (_, list) = call(&app, "GET", "/api/runs", None).await;
    assert_eq!(list["items"].as_array().unwrap().len(), 1);
    assert_eq!(list["total"], 1);
    assert_eq!(list["items"][0]["id"], 2);
    let (_, games) = call(&app, "GET", "/api/runs/2/games?generation=0", None).await;
    assert!(members(&games).contains(&shared));
    // Deleting again, or a run that cannot exist: 404.
    for uri in ["/api/runs/1", "/api/runs/x"] {
        let (status, v) = call(&app, "DELETE", uri, None).await;
        assert_eq!(
            (status, error(&v).0),
            (StatusCode::NOT_FOUND, "not_found"),
            "{uri}"
        );
    }
}

#[tokio::test]
async fn deleting_a_run_needs_the_token() {
    let (app, _dir) = app(Some("t0k")).await;
    let (status, v) = call(&app, "DELETE", "/api/runs/1", None).await;
    assert_eq!(
        (status, error(&v).0),
        (StatusCode::UNAUTHORIZED, "unauthorized")
    );
}

/// A quarantine stays until the operator clears it: the name may join
/// again, and a second clear finds nothing.
#[tokio::test]
async fn a_quarantine_is_cleared_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let store = Store::open(&dir.path().join("q.db")).await.unwrap();
    let coordinator = Coordinator::load(store.clone(), Duration::from_secs(30))
        .await
        .unwrap();
    let app = router(AppState::new(coordinator, None));
    let liar = coordinator::game::WorkerId::new("w1-1");
    store.upsert_worker(&liar, "rack-9", 1, true).await.unwrap();
    store.quarantine_worker(&liar, "it lied").await.unwrap();
    assert_eq!(
        store.quarantined_name("rack-9").await.unwrap().as_deref(),
        Some("it lied")
    );
    let (status, v) = call(&app, "POST", "/api/workers/rack-9/clear", None).await;
    assert_eq!(status, StatusCode::OK, "{v}");
    assert_eq!(v, json!({"cleared": "rack-9", "workers": 1}));
    assert_eq!(store.quarantined_name("rack-9").await.unwrap(), None);
    let (status, v) = call(&app, "POST", "/api/workers/rack-9/clear", None).await;
    assert_eq!(status, StatusCode::NOT_FOUND, "{v}");
    assert!(
        v["error"]["message"].as_str().unwrap().contains("rack-9"),
        "{v}"
    );
}

/// Every list answers `{items, total, next}`; `next` walks the pages to the
/// end, keeping the other parameters.
#[tokio::test]
async fn lists_answer_items_total_and_the_next_page() {
    let (app, _dir) = app(None).await;
    for _ in 0..5 {
        let (status, _) = call(
            &app,
            "POST",
            "/api/runs",
            Some(r#"{"population": 4, "generations": 1}"#),
        )
        .await;
        assert_eq!(status, StatusCode::CREATED);
    }
    let mut seen = Vec::new();
    let mut next = Some("/api/runs?sort=oldest&limit=2".to_string());
    while let Some(uri) = next {
        let (status, page) = call(&app, "GET", &uri, None).await;
        assert_eq!(status, StatusCode::OK, "{uri}: {page}");
        assert_eq!(page["total"], 5, "{uri}");
        seen.extend(
            page["items"]
                .as_array()
                .unwrap()
                .iter()
                .map(|r| r["id"].as_i64().unwrap()),
        );
        next = page["next"].as_str().map(String::from);
        if let Some(n) = &next {
            assert!(
                n.starts_with("/api/runs?") && n.contains("sort=oldest") && n.contains("limit=2"),
                "{n}"
            );
        }
    }
    assert_eq!(seen, [1, 2, 3, 4, 5]);
    // Past the end: no items, no next page, the total still told.
    let (_, page) = call(&app, "GET", "/api/runs?offset=9", None).await;
    assert_eq!(page, json!({"items": [], "total": 5, "next": null}));
    // A run's games (P = 4: 8 games), paged the same way.
    let (_, games) = call(&app, "GET", "/api/runs/1/games?generation=0&limit=3", None).await;
    assert_eq!(games["total"], 8, "{games}");
    assert_eq!(games["items"].as_array().unwrap().len(), 3);
    assert_eq!(
        games["next"],
        "/api/runs/1/games?generation=0&limit=3&offset=3"
    );
    let (_, more) = call(&app, "GET", games["next"].as_str().unwrap(), None).await;
    assert_eq!(
        more["next"],
        "/api/runs/1/games?generation=0&limit=3&offset=6"
    );
    let (_, rest) = call(&app, "GET", more["next"].as_str().unwrap(), None).await;
    assert_eq!(rest["items"].as_array().unwrap().len(), 2);
    assert!(rest["next"].is_null());
    // The workers list keeps its connected count beside the page.
    let (_, workers) = call(&app, "GET", "/api/workers", None).await;
    assert_eq!(
        workers,
        json!({"items": [], "total": 0, "next": null, "connected": 0})
    );
}

/// Runs carry tags and a note (`PATCH`), and the runs list filters by
/// status, tag, name and configuration value; anything else is refused,
/// naming it.
#[tokio::test]
async fn runs_are_tagged_noted_and_filtered() {
    let (app, _dir) = app(None).await;
    for body in [
        r#"{"name": "paper a", "population": 4, "generations": 3}"#,
        r#"{"name": "strong b", "population": 6, "generations": 3, "game": {"placement": "home"}}"#,
        r#"{"name": "Paper c", "population": 6, "generations": 3, "mutation": {"weight_rate": 0.05}}"#,
    ] {
        let (status, v) = call(&app, "POST", "/api/runs", Some(body)).await;
        assert_eq!(status, StatusCode::CREATED, "{v}");
    }
    let (status, run) = call(
        &app,
        "PATCH",
        "/api/runs/2",
        Some(
            r#"{"tags": ["sweep", "home", "sweep"], "note": "**best** so far <script>x</script>"}"#,
        ),
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{run}");
    assert_eq!(
        run["tags"],
        json!(["sweep", "home"]),
        "a tag given twice is kept once"
    );
    assert_eq!(run["note"], "**best** so far <script>x</script>");
    let (_, run) = call(&app, "PATCH", "/api/runs/3", Some(r#"{"tags": ["sweep"]}"#)).await;
    assert_eq!(run["tags"], json!(["sweep"]));
    assert_eq!(run["note"], "", "a note not given is left as it was");
    pause(&app, 1).await;
    let ids = |v: &Value| -> Vec<i64> {
        v["items"]
            .as_array()
            .unwrap_or_else(|| panic!("{v}"))
            .iter()
            .map(|r| r["id"].as_i64().unwrap())
            .collect()
    };
    for (query, want) in [
        ("", vec![3, 2, 1]),
        ("?sort=oldest", vec![1, 2, 3]),
        ("?tag=sweep", vec![3, 2]),
        ("?tag=home", vec![2]),
        ("?tag=nothing", vec![]),
        ("?status=paused", vec![1]),
        ("?status=running&tag=sweep", vec![3, 2]),
        ("?q=PAPER", vec![3, 1]),
        ("?config.population=6", vec![3, 2]),
        ("?config.game.placement=home", vec![2]),
        ("?config.mutation.weight_rate=0.05", vec![3]),
        (
            "?config.population=6&config.game.placement=anywhere",
            vec![3],
        ),
        ("?config.replays=true", vec![3, 2, 1]),
    ] {
        let (status, v) = call(&app, "GET", &format!("/api/runs{query}"), None).await;
        assert_eq!(status, StatusCode::OK, "{query}: {v}");
        assert_eq!(ids(&v), want, "{query}");
        assert_eq!(v["total"], want.len(), "{query}");
    }
    // The runs page filters by tag too, and shows the note rendered, its
    // HTML as text.
    let (_, _, index) = raw(&app, "/?tag=home").await;
    assert!(
        index.contains("strong b") && !index.contains("paper a"),
        "{index}"
    );
    let (_, _, page) = raw(&app, "/runs/2").await;
    assert!(
        page.contains("<strong>best</strong> so far &lt;script&gt;x&lt;/script&gt;"),
        "{page}"
    );
    for (query, names) in [
        ("?colour=red", "colour"),
        ("?status=done", "status"),
        ("?sort=up", "sort"),
        ("?tag=a&tag=b", "tag"),
        ("?config.populaton=6", "config.populaton"),
        ("?config.game=home", "config.game"),
        ("?config.population=six", "config.population"),
        ("?config.replays=yes", "config.replays"),
        ("?config.=1", "config."),
    ] {
        let (status, v) = call(&app, "GET", &format!("/api/runs{query}"), None).await;
        assert_eq!(status, StatusCode::BAD_REQUEST, "{query}: {v}");
        assert!(error(&v).1.contains(names), "{query}: {v}");
    }
    for (body, names) in [
        (r#"{"tags": [""]}"#, "tags[0]"),
        (r#"{"tags": ["ok", " padded"]}"#, "tags[1]"),
        (r#"{"tags": ["a\nb"]}"#, "tags[0]"),
        (r#"{"tags": "one"}"#, "tags"),
        (r#"{"colour": "red"}"#, "colour"),
        (r#"{"generations": 2000000}"#, "generations"),
    ] {
        let (status, v) = call(&app, "PATCH", "/api/runs/1", Some(body)).await;
        assert_eq!(status, StatusCode::BAD_REQUEST, "{body}: {v}");
        assert!(error(&v).1.contains(names), "{body}: {v}");
    }
    // Not longer than planned: the run's state refuses it (409), and the
    // tags asked for with it are not set either.
    let (status, v) = call(
        &app,
        "PATCH",
        "/api/runs/1",
        Some(r#"{"generations": 2, "tags": ["kept-out"]}"#),
    )
    .await;
    assert_eq!(status, StatusCode::CONFLICT, "{v}");
    assert!(error(&v).1.contains("not shortened"), "{v}");
    let (status, v) = call(
        &app,
        "GET",
        &format!("/api/runs?tag={}", "t".repeat(65)),
        None,
    )
    .await;
    assert_eq!(status, StatusCode::BAD_REQUEST, "{v}");
    let long = format!(r#"{{"note": "{}"}}"#, "x".repeat(64 * 1024 + 1));
    let (status, v) = call(&app, "PATCH", "/api/runs/1", Some(&long)).await;
    assert_eq!(status, StatusCode::BAD_REQUEST, "{v}");
    assert!(error(&v).1.contains("note"), "{v}");
    let (status, _) = call(&app, "PATCH", "/api/runs/9", Some(r#"{"tags": []}"#)).await;
    assert_eq!(status, StatusCode::NOT_FOUND);
    // Nothing refused was stored.
    let (_, run) = call(&app, "GET", "/api/runs/1", None).await;
    assert_eq!(
        (
            run["tags"].clone(),
            run["note"].clone(),
            run["generations"].clone()
        ),
        (json!([]), json!(""), json!(3))
    );
    // An extension of a run that has not finished: its length, not its
    // configuration as created.
    let (status, run) = call(&app, "PATCH", "/api/runs/1", Some(r#"{"generations": 5}"#)).await;
    assert_eq!(status, StatusCode::OK, "{run}");
    assert_eq!(
        (
            run["generations"].clone(),
            run["extended_from"].clone(),
            run["config"]["generations"].clone()
        ),
        (json!(5), json!(3), json!(3))
    );
    // A run whose generation being played is its last, against
    // training.final_opponents: that tournament would have been another in
    // a longer run, so it is not extended.
    let (status, v) = call(
        &app,
        "POST",
        "/api/runs",
        Some(r#"{"name": "finals", "population": 6, "generations": 1, "training": {"final_opponents": 2}}"#),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED, "{v}");
    let id = v["id"].as_i64().unwrap();
    let (status, v) = call(
        &app,
        "PATCH",
        &format!("/api/runs/{id}"),
        Some(r#"{"generations": 4}"#),
    )
    .await;
    assert_eq!(status, StatusCode::CONFLICT, "{v}");
    assert!(error(&v).1.contains("final_opponents"), "{v}");
}

async fn pause(app: &axum::Router, id: i64) {
    let (status, v) = call(app, "POST", &format!("/api/runs/{id}/pause"), None).await;
    assert_eq!(status, StatusCode::OK, "{v}");
}

/// `POST /api/experiments` creates an experiment's runs (arms × seeds, each
/// named after its arm and seed); it is listed, read by arm, paused and
/// resumed as one, drawn on its page, exported, and deleted with its runs.
#[tokio::test]
async fn experiments_are_created_with_their_runs_and_handled_as_one() {
    let (app, _dir) = app(None).await;
    let body = r#"{"name": "wr", "seeds": [1, 2],
        "config": {"population": 4, "generations": 3},
        "sweep": {"mutation.weight_rate": [0.05, 0.1]}, "unseen": ["open"], "games": 40}"#;
    let (status, created) = call(&app, "POST", "/api/experiments", Some(body)).await;
    assert_eq!(status, StatusCode::CREATED, "{created}");
    assert_eq!(created, json!({"id": 1, "runs": [1, 2, 3, 4]}));
    let (_, run) = call(&app, "GET", "/api/runs/4", None).await;
    assert_eq!(run["name"], "wr/mutation.weight_rate=0.1/seed-2");
    assert_eq!(run["config"]["mutation"]["weight_rate"], 0.1);
    assert_eq!(run["config"]["seed"], 2);
    // The same name again: refused, nothing stored.
    let (status, v) = call(&app, "POST", "/api/experiments", Some(body)).await;
    assert_eq!(
        (status, error(&v).0),
        (StatusCode::CONFLICT, "conflict"),
        "{v}"
    );
    let (_, runs) = call(&app, "GET", "/api/runs", None).await;
    assert_eq!(runs["total"], 4);
    let (status, list) = call(&app, "GET", "/api/experiments", None).await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(
        (list["total"].clone(), list["items"][0]["planned"].clone()),
        (json!(1), json!(4))
    );
    let (_, e) = call(&app, "GET", "/api/experiments/1", None).await;
    // Stored with the engine it was created with written in.
    assert_eq!(
        e["experiment"]["spec"]["config"]["game"]["engine"],
        json!(neural::Engine::FOR_NEW_RUNS.number()),
        "{e}"
    );
    let arms: Vec<(String, Vec<i64>)> = e["arms"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| {
            let runs = a["runs"]
                .as_array()
                .unwrap()
                .iter()
                .map(|r| r["id"].as_i64().unwrap())
                .collect();
            (a["arm"].as_str().unwrap().to_string(), runs)
        })
        .collect();
    assert_eq!(
        arms,
        [
            ("mutation.weight_rate=0.05".to_string(), vec![1, 2]),
            ("mutation.weight_rate=0.1".to_string(), vec![3, 4]),
        ]
    );
    // Paused and resumed as one.
    let (status, e) = call(&app, "POST", "/api/experiments/1/pause", None).await;
    assert_eq!(status, StatusCode::OK, "{e}");
    let statuses = |e: &Value| -> Vec<String> {
        e["arms"]
            .as_array()
            .unwrap()
            .iter()
            .flat_map(|a| {
                a["runs"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|r| r["status"].as_str().unwrap().to_string())
            })
            .collect()
    };
    assert_eq!(statuses(&e), ["paused"; 4]);
    let (_, e) = call(&app, "POST", "/api/experiments/1/resume", None).await;
    assert_eq!(statuses(&e), ["running"; 4]);
    // Its page, and the runs page's list of experiments.
    let (status, _, page) = raw(&app, "/experiments/1").await;
    assert_eq!(status, StatusCode::OK);
    assert!(
        page.contains("Experiment 1: wr") && page.contains("<code>mutation.weight_rate=0.1</code>"),
        "{page}"
    );
    assert!(
        page.contains("Nelson et al.") || page.contains("No measurement yet"),
        "{page}"
    );
    let (_, _, index) = raw(&app, "/").await;
    assert!(
        index.contains(r#"<a href="/experiments/1">1</a>"#),
        "{index}"
    );
    let (_, export) = call(&app, "GET", "/api/experiments/1/export.json", None).await;
    assert_eq!(export["format"], "evoctf-experiment/1");
    assert_eq!(export["arms"][1]["runs"][0]["seed"], 1);
    let (status, kind, csv) = raw(&app, "/api/experiments/1/export.csv").await;
    assert_eq!((status, kind.as_str()), (StatusCode::OK, "text/csv"));
    assert_eq!(
        csv, "arm,seed,run,generation,best,mean,poorest,wins,positive\n",
        "no generation finished yet"
    );
    // Deleted with its runs.
    let (status, d) = call(&app, "DELETE", "/api/experiments/1", None).await;
    assert_eq!(status, StatusCode::OK, "{d}");
    assert_eq!(
        (d["deleted"].clone(), d["runs"].clone()),
        (json!(1), json!(4))
    );
    let (_, runs) = call(&app, "GET", "/api/runs", None).await;
    assert_eq!(runs["total"], 0);
    for (method, uri) in [
        ("GET", "/api/experiments/1"),
        ("DELETE", "/api/experiments/1"),
        ("GET", "/api/experiments/x"),
    ] {
        let (status, v) = call(&app, method, uri, None).await;
        assert_eq!(status, StatusCode::NOT_FOUND, "{method} {uri}: {v}");
    }
}

#[tokio::test]
async fn bad_experiments_are_refused_naming_the_field() {
    let (app, _dir) = app(Some("t0k")).await;
    let (status, v) = call(
        &app,
        "POST",
        "/api/experiments",
        Some(r#"{"name": "a", "seeds": [1]}"#),
    )
    .await;
    assert_eq!(
        (status, error(&v).0),
        (StatusCode::UNAUTHORIZED, "unauthorized")
    );
    let post = |body: &'static str| {
        let app = app.clone();
        async move {
            let req = Request::builder()
                .method("POST")
                .uri("/api/experiments")
                .header("content-type", "application/json")
                .header("authorization", "Bearer t0k")
                .body(Body::from(body))
                .unwrap();
            let res = app.oneshot(req).await.unwrap();
            let status = res.status();
            let bytes = res.into_body().collect().await.unwrap().to_bytes();
            (status, serde_json::from_slice::<Value>(&bytes).unwrap())
        }
    };
    for (body, field) in [
        ("[]", "expected a JSON object"),
        (r#"{"seeds": [1]}"#, "name"),
        (
            r#"{"name": "a", "seeds": [1], "config": {"populaton": 4}}"#,
            "config.populaton",
        ),
        (
            r#"{"name": "a", "seeds": [1], "sweep": {"mutation.weight_rat": [0.1]}}"#,
            "sweep.mutation.weight_rat",
        ),
        (
            r#"{"name": "a", "seeds": [1], "unseen": ["fig6"]}"#,
            "unseen[0]",
        ),
        (
            r#"{"name": "a", "seeds": [1], "config": {"seed_genomes": ["00"]}}"#,
            "seed_genomes[0]",
        ),
    ] {
        let (status, v) = post(body).await;
        assert_eq!(status, StatusCode::BAD_REQUEST, "{body}: {v}");
        assert!(error(&v).1.contains(field), "{body}: {v}");
    }
    let (_, list) = call(&app, "GET", "/api/experiments", None).await;
    assert_eq!(list["total"], 0, "nothing refused was stored");
}

/// An experiment stored without all its runs (the coordinator died while
/// it created them) gets the rest when the coordinator starts again.
#[tokio::test]
async fn an_experiment_a_crash_left_incomplete_is_completed_at_start() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("e.db");
    let spec = evolution::experiment::ExperimentSpec::parse(
        r#"{"name": "half", "seeds": [1, 2, 3], "config": {"population": 4, "generations": 2}}"#,
        evolution::config::Format::Json,
    )
    .unwrap();
    {
        let store = Store::open(&db).await.unwrap();
        store.create_experiment(&spec).await.unwrap();
        store.close().await;
    }
    let store = Store::open(&db).await.unwrap();
    let coordinator = Coordinator::load(store, Duration::from_secs(30))
        .await
        .unwrap();
    let runs = coordinator
        .experiment_runs(coordinator::game::ExperimentId::new(1))
        .await
        .unwrap();
    let names: Vec<&str> = runs.iter().map(|r| r.name.as_str()).collect();
    assert_eq!(names, ["half/seed-1", "half/seed-2", "half/seed-3"]);
    // Complete now: a run deleted from it is not made again at a start.
    let one = runs[0].id;
    coordinator.set_paused(one, true).await.unwrap();
    coordinator.delete_run(one).await.unwrap().unwrap();
    coordinator.close_store().await;
    drop(coordinator);
    let store = Store::open(&db).await.unwrap();
    let coordinator = Coordinator::load(store, Duration::from_secs(30))
        .await
        .unwrap();
    let runs = coordinator
        .experiment_runs(coordinator::game::ExperimentId::new(1))
        .await
        .unwrap();
    assert_eq!(runs.len(), 2, "the deleted run stays deleted");
}

/// `/compare?runs=…`: two to six runs, their configurations' differences
/// named key by key and their curves drawn together.
#[tokio::test]
async fn runs_are_compared_key_by_key() {
    let (app, _dir) = app(None).await;
    for body in [
        r#"{"name": "a", "population": 4, "generations": 2}"#,
        r#"{"name": "b", "population": 6, "generations": 2, "game": {"placement": "home"}}"#,
        r#"{"name": "c", "population": 4, "generations": 2}"#,
    ] {
        let (status, v) = call(&app, "POST", "/api/runs", Some(body)).await;
        assert_eq!(status, StatusCode::CREATED, "{v}");
    }
    let (status, _, page) = raw(&app, "/compare?runs=1,2").await;
    assert_eq!(status, StatusCode::OK, "{page}");
    for row in [
        "<tr><td><code>population</code></td><td><code>4</code></td><td><code>6</code></td></tr>",
        "<tr><td><code>game.placement</code></td><td><code>&quot;anywhere&quot;</code></td><td><code>&quot;home&quot;</code></td></tr>",
    ] {
        assert!(page.contains(row), "{row}: {page}");
    }
    assert!(
        !page.contains("<code>generations</code>"),
        "the same in both: {page}"
    );
    let (_, _, same) = raw(&app, "/compare?runs=1,3").await;
    assert!(same.contains("Nowhere but their names"), "{same}");
    for bad in [
        "/compare?runs=1",
        "/compare?runs=1,1",
        "/compare?runs=1,x",
        "/compare?runs=1,2,3,4,5,6,7",
        "/compare",
        "/compare?runs=1,2&colour=red",
    ] {
        let (status, _, body) = raw(&app, bad).await;
        assert_eq!(status, StatusCode::BAD_REQUEST, "{bad}: {body}");
    }
    let (status, _, _) = raw(&app, "/compare?runs=1,9").await;
    assert_eq!(status, StatusCode::NOT_FOUND);
}

/// A long run's charts, thinned by the store in SQL, are the charts of all
/// its generations thinned by `dashboard::charts`, byte for byte: the plain
/// view and a zoom (the release-0.4 fixture's run grown to 1,237
/// generations whose statistics differ from one to the next).
#[tokio::test]
async fn a_long_runs_charts_are_the_charts_of_every_generation() {
    use dashboard::charts::{self, GenerationPoint, View};
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("long.db");
    std::fs::copy(
        concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../store/tests/fixtures/release-0.4.0-f0afaac.db"
        ),
        &db,
    )
    .unwrap();
    Store::open(&db).await.unwrap().close().await;
    {
        use sqlx::{ConnectOptions, Connection};
        let mut c = sqlx::sqlite::SqliteConnectOptions::new()
            .filename(&db)
            .connect()
            .await
            .unwrap();
        for sql in [
            "WITH RECURSIVE n(g) AS (SELECT 10 UNION ALL SELECT g + 1 FROM n WHERE g + 1 < 1237)
             INSERT INTO generations (run_id, generation, best, mean, poorest, wins, positive,
                                      champion, duration_ms, finished_at)
             SELECT 1, g, 0, 0, 0, 0, 0, champion, duration_ms, finished_at
             FROM n, generations WHERE run_id = 1 AND generation = 9",
            "UPDATE generations SET best = ((generation * 37) % 101) / 7.0,
                                    mean = ((generation * 13) % 17) / 3.0 - 2.0,
                                    poorest = -((generation * 7) % 23) / 5.0,
                                    wins = (generation * 11) % 13,
                                    positive = (generation * 5) % 9
             WHERE run_id = 1",
            "UPDATE runs SET status = 'finished', generations_done = 1237 WHERE id = 1",
        ] {
            sqlx::query(sql).execute(&mut c).await.unwrap();
        }
        c.close().await.unwrap();
    }
    let store = Store::open(&db).await.unwrap();
    let all: Vec<GenerationPoint> = store
        .generation_points(ids::RunId::new(1), 0, u32::MAX, 0)
        .await
        .unwrap()
        .points
        .iter()
        .map(|p| GenerationPoint {
            generation: p.generation,
            best: p.best,
            mean: p.mean,
            poorest: p.poorest,
            wins: p.wins,
            positive: p.positive,
        })
        .collect();
    assert_eq!(all.len(), 1237);
    let coordinator = Coordinator::load(store, Duration::from_secs(30))
        .await
        .unwrap();
    let app = router(AppState::new(coordinator, None));
    // The fixture's run is of population 6.
    let population = 6;
    let zoom = View {
        from: Some(100),
        to: Some(1000),
        ..View::default()
    };
    for (uri, want) in [
        (
            "/api/runs/1/charts/fitness.svg",
            charts::fitness_svg(&all).unwrap(),
        ),
        (
            "/api/runs/1/charts/wins.svg",
            charts::wins_svg(&all, population).unwrap(),
        ),
        (
            "/api/runs/1/charts/fitness.svg?from=100&to=1000",
            charts::fitness_svg_in(&all, zoom).unwrap(),
        ),
        (
            "/api/runs/1/charts/wins.svg?from=100&to=1000",
            charts::wins_svg_in(&all, population, zoom).unwrap(),
        ),
    ] {
        let (status, _, body) = raw(&app, uri).await;
        assert_eq!(status, StatusCode::OK, "{uri}");
        assert!(
            body == want,
            "{uri} differs from the chart of every generation"
        );
    }
}

/// A web page on another site cannot change a coordinator that has no
/// token (on loopback every change is authorised): a form post (any
/// content type but JSON, body or none) and a browser's request from
/// another origin are refused, naming the header, and change nothing.
#[tokio::test]
async fn a_cross_site_form_post_changes_nothing() {
    let (app, _dir) = app(None).await;
    let (status, _) = call(
        &app,
        "POST",
        "/api/runs",
        Some(r#"{"name": "mine", "population": 4, "generations": 2}"#),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED);
    let send = |method: &'static str,
                uri: &'static str,
                headers: Vec<(&'static str, &'static str)>,
                body: &'static str| {
        let app = app.clone();
        async move {
            let mut req = Request::builder()
                .method(method)
                .uri(uri)
                .header("host", "127.0.0.1:8080");
            for (name, value) in headers {
                req = req.header(name, value);
            }
            let res = app
                .oneshot(req.body(Body::from(body)).unwrap())
                .await
                .unwrap();
            let status = res.status();
            let bytes = res.into_body().collect().await.unwrap().to_bytes();
            (status, String::from_utf8_lossy(&bytes).into_owned())
        }
    };
    let form = ("content-type", "application/x-www-form-urlencoded");
    let evil = ("origin", "http://evil.example");
    let cross = ("sec-fetch-site", "cross-site");
    for (method, uri, headers, body, names) in [
        // A body-less form post to pause the run.
        (
            "POST",
            "/api/runs/1/pause",
            vec![form, evil, cross],
            "",
            "Content-Type",
        ),
        (
            "POST",
            "/api/runs/1/pause",
            vec![("content-type", "text/plain")],
            "",
            "Content-Type",
        ),
        // A form that creates a run, and one that tags it.
        (
            "POST",
            "/api/runs",
            vec![form],
            "name=theirs",
            "Content-Type",
        ),
        (
            "PATCH",
            "/api/runs/1",
            vec![("content-type", "text/plain"), evil],
            r#"{"tags": ["x"]}"#,
            "Content-Type",
        ),
        // A cross-site fetch with no body, as a browser sends it.
        (
            "POST",
            "/api/runs/1/pause",
            vec![cross, evil],
            "",
            "Sec-Fetch-Site",
        ),
        ("DELETE", "/api/runs/1", vec![evil], "", "Origin"),
        (
            "POST",
            "/api/experiments/1/pause",
            vec![("origin", "null")],
            "",
            "Origin",
        ),
        // Another port of the same host is another origin.
        (
            "POST",
            "/api/runs/1/pause",
            vec![("origin", "http://127.0.0.1:3000")],
            "",
            "Origin",
        ),
        (
            "POST",
            "/api/runs/1/pause",
            vec![("sec-fetch-site", "same-site")],
            "",
            "Sec-Fetch-Site",
        ),
    ] {
        let (status, body) = send(method, uri, headers, body).await;
        assert_eq!(status, StatusCode::BAD_REQUEST, "{method} {uri}: {body}");
        assert!(body.contains(names), "{method} {uri} names {names}: {body}");
    }
    let (_, run) = call(&app, "GET", "/api/runs/1", None).await;
    assert_eq!(run["status"], "running", "not paused");
    assert_eq!(run["tags"], json!([]), "not tagged");
    let (_, list) = call(&app, "GET", "/api/runs", None).await;
    assert_eq!(list["total"], 1, "no run created");
    // The dashboard's own page (same origin) and a command-line client
    // (no browser headers, no body) still change things.
    let (status, body) = send(
        "POST",
        "/api/runs/1/pause",
        vec![
            ("origin", "http://127.0.0.1:8080"),
            ("sec-fetch-site", "same-origin"),
            ("content-type", "application/json"),
        ],
        "",
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{body}");
    let (status, body) = send("POST", "/api/runs/1/resume", vec![], "").await;
    assert_eq!(status, StatusCode::OK, "{body}");
    // Behind a reverse proxy the Host is not the page's: a browser that
    // says the request is its own page's is believed.
    let (status, body) = send(
        "POST",
        "/api/runs/1/pause",
        vec![
            ("origin", "https://evoctf.lab.example"),
            ("sec-fetch-site", "same-origin"),
        ],
        "",
    )
    .await;
    assert_eq!(status, StatusCode::OK, "{body}");
}

/// A request with these headers; the status, the headers and the body.
async fn send(
    app: &axum::Router,
    method: &str,
    uri: &str,
    headers: &[(&str, &str)],
    body: Option<&str>,
) -> (StatusCode, axum::http::HeaderMap, String) {
    let mut req = Request::builder().method(method).uri(uri);
    for (name, value) in headers {
        req = req.header(*name, *value);
    }
    let req = req
        .body(body.map_or_else(Body::empty, |b| Body::from(b.to_string())))
        .unwrap();
    let res = app.clone().oneshot(req).await.unwrap();
    let (status, headers) = (res.status(), res.headers().clone());
    let bytes = res.into_body().collect().await.unwrap().to_bytes();
    (status, headers, String::from_utf8_lossy(&bytes).into())
}

/// A coordinator served beyond loopback (reads private), its operator's
/// token `op`, with one run.
async fn private_app() -> (axum::Router, tempfile::TempDir) {
    let dir = tempfile::tempdir().unwrap();
    let store = Store::open(&dir.path().join("private.db")).await.unwrap();
    let coordinator = Coordinator::load(store, Duration::from_secs(30))
        .await
        .unwrap();
    let state = AppState {
        scrape_token: Some("scrape".into()),
        ..AppState::new(coordinator, Some("op".into())).private_reads()
    };
    let app = router(state);
    let json = ("content-type", "application/json");
    let (status, _, run) = send(
        &app,
        "POST",
        "/api/runs",
        &[json, ("authorization", "Bearer op")],
        Some(r#"{"population": 4, "generations": 1}"#),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED, "{run}");
    (app, dir)
}

/// With reads private, every route of the OpenAPI document (walked, so a
/// route added later cannot be forgotten), every page, and a path no one
/// routed, answers 401 without a token; `/healthz` stays open. With the
/// operator's token every read answers; a reader's token reads and changes
/// nothing; the scrape token reads `/metrics` only.
#[tokio::test]
async fn with_reads_private_nothing_answers_without_a_token() {
    let (app, _dir) = private_app().await;
    let op = ("authorization", "Bearer op");
    let json = ("content-type", "application/json");
    let (status, _, doc) = send(&app, "GET", "/api/openapi.json", &[op], None).await;
    assert_eq!(status, StatusCode::OK);
    let doc: Value = serde_json::from_str(&doc).unwrap();
    let operations = operations(&doc);
    assert!(operations.len() >= 40, "{operations:?}");
    // A reader, issued by the operator.
    let (status, _, issued) = send(
        &app,
        "POST",
        "/api/readers",
        &[op, json],
        Some(r#"{"name": "lab"}"#),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED, "{issued}");
    let issued: Value = serde_json::from_str(&issued).unwrap();
    let reader = format!("Bearer {}", issued["token"].as_str().unwrap());
    let reader = ("authorization", reader.as_str());
    for (method, uri) in &operations {
        if uri == "/api/events" {
            continue; // answered below: a stream that does not end
        }
        let body = (method != "GET").then_some("{}");
        let (status, headers, text) = send(&app, method, uri, &[json], body).await;
        if uri == "/healthz" {
            assert_eq!(status, StatusCode::OK, "{method} {uri}: {text}");
            continue;
        }
        assert_eq!(status, StatusCode::UNAUTHORIZED, "{method} {uri}: {text}");
        assert_eq!(headers["www-authenticate"], "Bearer", "{method} {uri}");
        assert!(text.contains("\"unauthorized\""), "{method} {uri}: {text}");
        // A wrong token is no token.
        let wrong = ("authorization", "Bearer nope");
        let (status, _, _) = send(&app, method, uri, &[json, wrong], body).await;
        assert_eq!(status, StatusCode::UNAUTHORIZED, "{method} {uri}");
        if method == "GET" {
            // The operator and a reader read it (it answers: maybe 404 for
            // a name no one has, but not 401 or 403).
            for who in [op, reader] {
                let (status, _, text) = send(&app, method, uri, &[who], None).await;
                assert!(
                    !matches!(status, StatusCode::UNAUTHORIZED | StatusCode::FORBIDDEN),
                    "{method} {uri} as {}: {status} {text}",
                    who.1
                );
            }
        } else {
            // A reader changes nothing.
            let (status, _, text) = send(&app, method, uri, &[json, reader], body).await;
            assert_eq!(status, StatusCode::FORBIDDEN, "{method} {uri}: {text}");
            assert!(text.contains("reads only"), "{text}");
        }
    }
    let (status, _, _) = send(&app, "GET", "/api/events", &[], None).await;
    assert_eq!(status, StatusCode::UNAUTHORIZED);
    // What a reader and the operator read with 200.
    for uri in [
        "/api/runs",
        "/api/runs/1",
        "/api/workers",
        "/metrics",
        "/api/readers",
    ] {
        for who in [op, reader] {
            let (status, _, text) = send(&app, "GET", uri, &[who], None).await;
            assert_eq!(status, StatusCode::OK, "{uri} as {}: {text}", who.1);
        }
    }
    // The pages, and a path no route has: the login form, with 401.
    for uri in [
        "/",
        "/runs/1",
        "/experiments/1",
        "/compare?runs=1",
        "/no/such/page",
    ] {
        let (status, _, page) = send(&app, "GET", uri, &[], None).await;
        assert_eq!(status, StatusCode::UNAUTHORIZED, "{uri}");
        assert!(page.contains(r#"action="/login""#), "{uri}: {page}");
        assert!(
            page.contains(&format!(
                r#"name="next" value="{}""#,
                uri.replace('&', "&amp;")
            )),
            "{uri}: {page}"
        );
    }
    for uri in ["/", "/runs/1"] {
        let (status, _, _) = send(&app, "GET", uri, &[reader], None).await;
        assert_eq!(status, StatusCode::OK, "{uri}");
    }
    // Open to anyone: the health check, the login form, the script.
    for uri in ["/healthz", "/login", "/static/dashboard.js"] {
        let (status, _, _) = send(&app, "GET", uri, &[], None).await;
        assert_eq!(status, StatusCode::OK, "{uri}");
    }
    // The scrape token reads /metrics, and nothing else.
    let scrape = ("authorization", "Bearer scrape");
    let (status, _, metrics) = send(&app, "GET", "/metrics", &[scrape], None).await;
    assert_eq!(status, StatusCode::OK);
    assert!(metrics.contains("evoctf_"), "{metrics}");
    for (method, uri) in [
        ("GET", "/api/runs"),
        ("GET", "/"),
        ("POST", "/api/runs/1/pause"),
    ] {
        let (status, _, text) = send(&app, method, uri, &[scrape, json], None).await;
        assert_eq!(status, StatusCode::FORBIDDEN, "{method} {uri}: {text}");
    }
    // Revoked, the reader's token reads nothing.
    let (status, _, _) = send(&app, "DELETE", "/api/readers/lab", &[op, json], None).await;
    assert_eq!(status, StatusCode::OK);
    let (status, _, _) = send(&app, "GET", "/api/runs", &[reader], None).await;
    assert_eq!(status, StatusCode::UNAUTHORIZED);
}

/// The login page opens a session with the operator's or a reader's token
/// (a cookie that is HttpOnly and SameSite=Strict, Secure behind HTTPS): a
/// browser reads with it, an operator's session changes too, a reader's
/// does not; revoking the reader or logging out ends it.
#[tokio::test]
async fn the_login_page_opens_a_session_a_browser_reads_with() {
    let (app, _dir) = private_app().await;
    let op = ("authorization", "Bearer op");
    let json = ("content-type", "application/json");
    let form = ("content-type", "application/x-www-form-urlencoded");
    let (_, _, issued) = send(
        &app,
        "POST",
        "/api/readers",
        &[op, json],
        Some(r#"{"name": "lab"}"#),
    )
    .await;
    let token: Value = serde_json::from_str(&issued).unwrap();
    let token = token["token"].as_str().unwrap().to_string();
    // A wrong token: the form again, saying so.
    let (status, headers, page) = send(
        &app,
        "POST",
        "/login",
        &[form],
        Some("token=nope&next=%2Fruns%2F1"),
    )
    .await;
    assert_eq!(status, StatusCode::UNAUTHORIZED);
    assert!(headers.get("set-cookie").is_none());
    assert!(page.contains("neither the operator"), "{page}");
    // From another site's page: refused.
    let (status, _, _) = send(
        &app,
        "POST",
        "/login",
        &[form, ("sec-fetch-site", "cross-site")],
        Some(&format!("token={token}")),
    )
    .await;
    assert_eq!(status, StatusCode::BAD_REQUEST);
    // The reader's token, from this site's form, behind HTTPS.
    let (status, headers, _) = send(
        &app,
        "POST",
        "/login",
        &[
            form,
            ("sec-fetch-site", "same-origin"),
            ("x-forwarded-proto", "https"),
        ],
        Some(&format!("token={token}&next=%2Fruns%2F1")),
    )
    .await;
    assert_eq!(status, StatusCode::SEE_OTHER);
    assert_eq!(headers["location"], "/runs/1");
    let set = headers["set-cookie"].to_str().unwrap().to_string();
    for part in [
        "evoctf_session=",
        "HttpOnly",
        "SameSite=Strict",
        "Secure",
        "Path=/",
    ] {
        assert!(set.contains(part), "{set}");
    }
    let session = set.split(';').next().unwrap().to_string();
    let cookie = ("cookie", session.as_str());
    let (status, _, page) = send(&app, "GET", "/runs/1", &[cookie], None).await;
    assert_eq!(status, StatusCode::OK, "{page}");
    let (status, _, _) = send(&app, "GET", "/api/runs", &[cookie], None).await;
    assert_eq!(status, StatusCode::OK);
    let (status, _, _) = send(&app, "POST", "/api/runs/1/pause", &[cookie, json], None).await;
    assert_eq!(
        status,
        StatusCode::FORBIDDEN,
        "a reader's session changes nothing"
    );
    // Plain HTTP: no Secure (the browser would not send it back).
    let (_, headers, _) = send(
        &app,
        "POST",
        "/login",
        &[form],
        Some(&format!("token={token}")),
    )
    .await;
    assert!(!headers["set-cookie"].to_str().unwrap().contains("Secure"));
    // The operator's session (JSON, as a script logs in) changes too, from
    // this site only.
    let (status, headers, _) =
        send(&app, "POST", "/login", &[json], Some(r#"{"token": "op"}"#)).await;
    assert_eq!(status, StatusCode::SEE_OTHER);
    let operator = headers["set-cookie"]
        .to_str()
        .unwrap()
        .split(';')
        .next()
        .unwrap()
        .to_string();
    let operator = ("cookie", operator.as_str());
    let (status, _, text) = send(&app, "POST", "/api/runs/1/pause", &[operator, json], None).await;
    assert_eq!(status, StatusCode::OK, "{text}");
    let (status, _, _) = send(
        &app,
        "POST",
        "/api/runs/1/resume",
        &[operator, json, ("sec-fetch-site", "cross-site")],
        None,
    )
    .await;
    assert_eq!(status, StatusCode::BAD_REQUEST, "not from another site");
    // Logged out: the session reads nothing.
    let (status, headers, _) = send(&app, "POST", "/logout", &[operator], None).await;
    assert_eq!(status, StatusCode::SEE_OTHER);
    assert!(
        headers["set-cookie"]
            .to_str()
            .unwrap()
            .contains("Max-Age=0")
    );
    let (status, _, _) = send(&app, "GET", "/api/runs", &[operator], None).await;
    assert_eq!(status, StatusCode::UNAUTHORIZED);
    // The reader revoked: its session ends with it.
    send(&app, "DELETE", "/api/readers/lab", &[op, json], None).await;
    let (status, _, _) = send(&app, "GET", "/runs/1", &[cookie], None).await;
    assert_eq!(status, StatusCode::UNAUTHORIZED);
    // A reader issued again under the name opens no session of the old one.
    let (status, _, _) = send(
        &app,
        "POST",
        "/api/readers",
        &[op, json],
        Some(r#"{"name": "lab"}"#),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED);
    let (status, _, _) = send(&app, "GET", "/runs/1", &[cookie], None).await;
    assert_eq!(status, StatusCode::UNAUTHORIZED);
    // After logging in, a browser goes to a path of this site only (a tab,
    // which a browser drops from a Location, makes no other site's).
    let (status, headers, _) = send(
        &app,
        "POST",
        "/login",
        &[form],
        Some("token=op&next=%2F%09%2Fevil.example"),
    )
    .await;
    assert_eq!(status, StatusCode::SEE_OTHER);
    assert_eq!(headers["location"], "/");
}

/// On loopback, as before: with no token everything reads and changes;
/// with one, reads stay open and changes need it.
#[tokio::test]
async fn on_loopback_reads_are_open_as_before() {
    let (open, _dir) = app(None).await;
    for uri in ["/api/runs", "/metrics", "/", "/api/readers"] {
        assert_eq!(raw(&open, uri).await.0, StatusCode::OK, "{uri}");
    }
    let (guarded, _dir) = app(Some("t0k")).await;
    for uri in ["/api/runs", "/metrics", "/", "/api/workers/credentials"] {
        assert_eq!(raw(&guarded, uri).await.0, StatusCode::OK, "{uri}");
    }
}
