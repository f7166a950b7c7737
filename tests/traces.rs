//! Traces: a coordinator and a worker export their spans over OTLP to a
//! receiver this test runs (built on the `opentelemetry-proto` crate's
//! gRPC service; no collector binary can be fetched here): the coordinator
//! over gRPC, the worker over HTTP/protobuf (under the service name its
//! OTEL_SERVICE_NAME gives). One generation is one trace:
//! its span, its pushes, the worker's play of each push (a child of the
//! push, across the process boundary), its close with the wait for the
//! last games, the breeding and the store, and the store's transaction.
//! REST requests and the stream's result batches are spans of their own;
//! no span is made per result.

use e2e::otlp::{Received, Receiver};
use e2e::*;
use std::time::Duration;
#[test]
fn one_generation_is_one_trace_from_its_queue_through_the_workers_play_to_its_store() {
    let receiver = Receiver::start(false);

    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("traces.log");
    let ports = Ports::new();
    let grpc_endpoint = receiver.grpc_endpoint();
    let mut coordinator = start_coordinator_with(
        &dir.path().join("traces.db"),
        &ports,
        &[
            "--no-default-run",
            "--local-workers",
            "0",
            "--trust-after",
            "0",
        ],
        &[
            ("OTEL_EXPORTER_OTLP_ENDPOINT", &grpc_endpoint),
            ("OTEL_EXPORTER_OTLP_PROTOCOL", "grpc"),
            ("OTEL_BSP_SCHEDULE_DELAY", "100"),
        ],
        &log,
    );
    let http_endpoint = receiver.http_endpoint();
    let mut worker = spawn_with(
        None,
        "worker",
        &[
            "--coordinator".into(),
            ports.grpc_url(),
            "--threads".into(),
            "1".into(),
            "--name".into(),
            "traced".into(),
        ],
        &[
            ("OTEL_EXPORTER_OTLP_ENDPOINT", &http_endpoint),
            ("OTEL_EXPORTER_OTLP_PROTOCOL", "http/protobuf"),
            ("OTEL_SERVICE_NAME", "worker-of-the-lab"),
            ("OTEL_BSP_SCHEDULE_DELAY", "100"),
        ],
        &log,
    );
    let config = r#"{"name": "traced", "seed": 5, "population": 6, "generations": 2,
        "replays": false, "game": {"max_ticks": 60}, "absolute_fitness": {"every": 0}}"#;
    let (status, body) = http(ports.http, "POST", "/api/runs", Some(config)).unwrap();
    assert_eq!(status, 201, "{body}");
    let started = std::time::Instant::now();
    wait_for(Duration::from_secs(120), || run_finished(ports.http, 1));
    eprintln!("the run took {:.1} s", started.elapsed().as_secs_f64());
    let games = metric(ports.http, "evoctf_results_total{outcome=\"accepted\"}") as usize;
    assert!(games > 0);
    assert!(http_get(ports.http, "/api/runs/1").is_ok());

    // The spans come within the exporters' delay (100 ms) of their end.
    let named = |spans: &[Received], name: &str| -> Vec<Received> {
        spans.iter().filter(|s| s.name == name).cloned().collect()
    };
    // A generation's span is named "generation" (no id in a name), its run
    // and number its attributes.
    let generation_of = |spans: &[Received], g: u32| -> Vec<Received> {
        spans
            .iter()
            .filter(|s| {
                s.name == "generation"
                    && s.attribute("evoctf.run") == Some("1")
                    && s.attribute("evoctf.generation") == Some(g.to_string().as_str())
            })
            .cloned()
            .collect()
    };
    let mut spans = Vec::new();
    wait_for_or(
        Duration::from_secs(30),
        || {
            spans = receiver.spans();
            !generation_of(&spans, 1).is_empty()
                && !named(&spans, "GET /api/runs/{id}").is_empty()
                && spans.iter().any(|s| s.service == "worker-of-the-lab")
        },
        || {
            format!(
                "the spans received: {:?}\n{}",
                receiver
                    .spans()
                    .iter()
                    .map(|s| (&s.service, &s.name))
                    .collect::<Vec<_>>(),
                log_tail(&log, 40)
            )
        },
    );
    eprintln!(
        "the spans came {:.1} s after the start",
        started.elapsed().as_secs_f64()
    );
    let one = |name: &str, parent: &Received| -> Received {
        let mut found: Vec<Received> = spans
            .iter()
            .filter(|s| s.name == name && s.parent == parent.id)
            .cloned()
            .collect();
        assert_eq!(
            found.len(),
            1,
            "one {name:?} under {:?}: {found:?}",
            parent.name
        );
        assert_eq!(
            found[0].trace, parent.trace,
            "{name:?} in its parent's trace"
        );
        found.remove(0)
    };

    // Generation 0: a root, its close with the wait for the last games,
    // the breeding and the store; the store's transaction in the store.
    let generation = generation_of(&spans, 0);
    assert_eq!(generation.len(), 1, "{generation:?}");
    let generation = &generation[0];
    assert!(
        generation.parent.is_empty(),
        "a generation is a trace's root"
    );
    assert_eq!(generation.service, "evoctf-coordinator");
    assert_eq!(generation.attribute("evoctf.generation"), Some("0"));
    let close = one("generation close", generation);
    one("last games", &close);
    one("breed", &close);
    let store = one("store close", &close);
    let transaction = one("store generation", &store);
    assert_eq!(transaction.attribute("db.system.name"), Some("sqlite"));

    // Its games were pushed under it, and the worker's play of each push
    // is the push's child, in the same trace.
    let pushes: Vec<&Received> = spans
        .iter()
        .filter(|s| s.name == "push" && s.parent == generation.id)
        .collect();
    assert!(!pushes.is_empty(), "no push under generation 0");
    let plays: Vec<&Received> = spans
        .iter()
        .filter(|s| s.service == "worker-of-the-lab" && s.name == "play")
        .collect();
    for push in &pushes {
        let play = plays
            .iter()
            .find(|p| p.parent == push.id)
            .unwrap_or_else(|| panic!("no play under push {push:?}: {plays:?}"));
        assert_eq!(play.trace, generation.trace);
        assert_eq!(play.attribute("evoctf.worker"), Some("traced"));
    }

    // Requests and batches are spans; results are not.
    let request = &named(&spans, "GET /api/runs/{id}")[0];
    assert_eq!(request.attribute("http.request.method"), Some("GET"));
    assert_eq!(request.attribute("http.route"), Some("/api/runs/{id}"));
    assert_eq!(request.attribute("http.response.status_code"), Some("200"));
    // A change's request holds its store transaction.
    let create = &named(&spans, "POST /api/runs")[0];
    assert_eq!(create.attribute("http.response.status_code"), Some("201"));
    one("store create_run", create);
    let batches = named(&spans, "evoctf.v1.Scheduler/Session results");
    assert!(!batches.is_empty());
    assert_eq!(batches[0].attribute("rpc.system"), Some("grpc"));
    let batched: usize = batches
        .iter()
        .map(|b| {
            b.attribute("evoctf.results")
                .unwrap()
                .parse::<usize>()
                .unwrap()
        })
        .sum();
    assert_eq!(batched, games, "every result in a batch's span");
    assert!(
        plays.len() < games && batches.len() < games,
        "{} plays and {} batches for {games} games: a span a result",
        plays.len(),
        batches.len()
    );
    // Stopped, each flushes its spans and exits at once.
    for (process, name) in [(&mut worker, "worker"), (&mut coordinator, "coordinator")] {
        let stopping = std::time::Instant::now();
        assert_eq!(
            process.terminate(Duration::from_secs(15)),
            Some(0),
            "the {name} did not stop cleanly:\n{}",
            log_tail(&log, 30)
        );
        eprintln!(
            "the {name} stopped in {:.1} s",
            stopping.elapsed().as_secs_f64()
        );
    }
    eprintln!(
        "traces: {} spans for {games} games ({} pushes of generation 0, {} plays, {} batches)",
        spans.len(),
        pushes.len(),
        plays.len(),
        batches.len()
    );
}
