//! Operations: liveness, the workers, Prometheus metrics.

use super::openapi::{ListErrors, PageParams};
use super::{ApiError, ApiQuery, AppState, Listed, Page, typed};
use crate::service::read::RunProgress;
use axum::Json;
use axum::extract::{OriginalUri, State};
use axum::response::Response;
use serde_json::{Value, json};
use std::fmt::Display;

/// Liveness
///
/// `ok`, or `degraded` with the reason while the database's disk is full
/// (the process is well and serves reads; restarting it would not help).
#[utoipa::path(
    get,
    operation_id = "metrics_healthz",
    path = "/healthz",
    tag = "meta",
    responses((status = 200, description = "`{\"status\": \"ok\"}`, or `degraded` with its reason"))
)]
pub(super) async fn healthz(State(s): State<AppState>) -> Json<Value> {
    if s.coordinator.storage_full() {
        return Json(json!({
            "status": "degraded",
            "reason": "the database's disk is full: runs wait for storage, no game is leased; reads work",
        }));
    }
    Json(json!({"status": "ok"}))
}

/// Workers, with the results accepted from each
///
/// Every worker that ever joined, with the results accepted from it and how
/// far its word counts (`trust`: `local`, `untrusted`, `trusted`,
/// `quarantined`, or null for a worker of an earlier coordinator process),
/// the credential it joined with (`credential`, null for the shared token),
/// how many of its results another worker agreed with (`agreed`, in this
/// process; null for a worker of an earlier one) and how many checks of its
/// results it passed since it was trusted (`checks_passed`, in this process;
/// null for a worker not trusted in it).
#[utoipa::path(
    get,
    operation_id = "metrics_workers",
    path = "/api/workers",
    tag = "workers",
    params(PageParams),
    responses(
        (status = 200, description = "a page of workers ({items, total, next}), and how many are connected (`connected`)", body = WorkersPage),
        ListErrors,
    )
)]
pub(super) async fn workers(
    State(s): State<AppState>,
    OriginalUri(uri): OriginalUri,
    ApiQuery(page): ApiQuery<Page>,
) -> Result<Json<Value>, ApiError> {
    let connected = s.coordinator.workers_connected();
    let window = page.window()?;
    let rows = s.coordinator.workers_page(window).await?;
    let list = Listed::new(rows, window, &uri, |w| {
        let trust = match (&w.quarantined_at, s.coordinator.trust_of(&w.id)) {
            (Some(_), _) => Some("quarantined"),
            (None, t) => t,
        };
        let standing = s.coordinator.standing_of(&w.id);
        let mut v = serde_json::to_value(&w).unwrap_or(Value::Null);
        v["trust"] = json!(trust);
        v["credential"] = json!(standing.credential);
        v["agreed"] = json!(standing.agreed);
        v["checks_passed"] = json!(standing.checks_passed);
        v
    });
    let mut body = serde_json::to_value(list).unwrap_or(Value::Null);
    body["connected"] = json!(connected);
    Ok(Json(body))
}

/// Prometheus metrics
///
/// In the text exposition format.
#[utoipa::path(
    get,
    operation_id = "metrics_prometheus",
    path = "/metrics",
    tag = "meta",
    responses((status = 200, description = "text exposition format", content_type = "text/plain", body = String))
)]
pub(super) async fn prometheus(State(s): State<AppState>) -> Result<Response, ApiError> {
    use std::sync::atomic::Ordering::Relaxed;
    let c = &s.coordinator.counters;
    let tally = s.coordinator.tally();
    let mut out = Exposition::default();
    let violations = c.violations.load(Relaxed);
    out.family(
        "evoctf_results_total",
        "counter",
        "Game results reported by workers, by what became of them: accepted (it counts for its game), duplicate (it agreed with the result accepted for its game), disagreed (a duplicate that disagreed: a determinism violation, refused), rejected (refused for any other reason).",
    );
    for (outcome, value) in [
        ("accepted", c.games_accepted.load(Relaxed)),
        ("duplicate", c.duplicates.load(Relaxed)),
        ("disagreed", violations),
        (
            "rejected",
            c.rejected.load(Relaxed).saturating_sub(violations),
        ),
    ] {
        out.sample("evoctf_results_total", &[("outcome", outcome)], value);
    }
    let integers: [(&str, &str, u64); 15] = [
        (
            "evoctf_results_verified_total",
            "Accepted results another worker agreed with (untrusted workers' results, and checks); counted in evoctf_results_total{outcome=\"accepted\"} as well.",
            tally.verified,
        ),
        (
            "evoctf_check_plays_total",
            "Games played again to check a result (the cost of verification).",
            tally.check_plays,
        ),
        (
            "evoctf_audits_total",
            "Runs' audits decided: a run's last generation closes once every check of its results that the audit asks for is decided (docs/RELIABILITY.md §3a).",
            tally.audits,
        ),
        (
            "evoctf_audit_checks_total",
            "Checks a run's audit queued beyond those queued as results counted (counted in evoctf_check_plays_total once played).",
            tally.audit_checks,
        ),
        (
            "evoctf_workers_quarantined_total",
            "Workers quarantined by this process (their results disagreed with the majority).",
            tally.quarantined,
        ),
        (
            "evoctf_rollbacks_total",
            "Runs sent back to an earlier generation because a quarantined worker's results fed it.",
            c.rollbacks.load(Relaxed),
        ),
        (
            "evoctf_storage_retries_failed_total",
            "Tries to write again while the database's disk was full that failed (one about every 500 ms while it is).",
            c.storage_retries_failed.load(Relaxed),
        ),
        (
            "evoctf_store_errors_total",
            "Store writes that failed and were not tried again at once (each is logged; what they would have stored is stored by a later write or at the next start).",
            c.store_errors.load(Relaxed),
        ),
        (
            "evoctf_leases_expired_total",
            "Leases that expired.",
            c.leases_expired.load(Relaxed),
        ),
        (
            "evoctf_leases_returned_total",
            "Leases handed back to the queue at once because their worker left (a protocol-4 stream that closed), was revoked or quarantined; each such game is leased again.",
            s.coordinator.leases_returned(),
        ),
        (
            "evoctf_backup_copies_total",
            "Copies of a game another worker holds, lent to an idle worker at a generation's end (the first result settles it).",
            s.coordinator.backups_lent(),
        ),
        (
            "evoctf_generations_total",
            "Generations closed by this process.",
            c.generations.load(Relaxed),
        ),
        (
            "evoctf_checks_pending",
            "Checks of accepted results not settled yet.",
            s.coordinator.checks_pending() as u64,
        ),
        (
            "evoctf_leases_outstanding",
            "Games leased and not yet reported.",
            s.coordinator.leases_outstanding() as u64,
        ),
        (
            "evoctf_genome_bytes",
            "Bytes the genomes of the runs' current generations hold in memory (the memory limit counts a run's twice for its close: the next generation is bred beside them).",
            s.coordinator.genome_bytes_held(),
        ),
    ];
    for (name, help, value) in integers {
        let kind = if name.ends_with("_total") {
            "counter"
        } else {
            "gauge"
        };
        out.one(name, kind, help, value);
    }
    out.one(
        "evoctf_close_seconds_total",
        "counter",
        "Time spent closing generations (fitness, breeding, hashing, storing the next) by this process.",
        c.close_us.load(Relaxed) as f64 / 1e6,
    );
    if let Some(cpu) = s.coordinator.close_cpu() {
        out.one(
            "evoctf_close_cpu_seconds_total",
            "counter",
            "CPU time spent closing generations: the close's own thread's, and the database writer's while it stored them.",
            cpu.as_secs_f64(),
        );
    }
    let threads = crate::threads::by_name();
    if !threads.is_empty() {
        out.family(
            "evoctf_thread_cpu_seconds_total",
            "counter",
            "CPU time of this process's threads, by name (evoctf-close: closes; evoctf-writer: every database write; evoctf-read: the reads; the rest: serving and the runtime).",
        );
        for (name, cpu) in &threads {
            out.sample(
                "evoctf_thread_cpu_seconds_total",
                &[("thread", name)],
                cpu.as_secs_f64(),
            );
        }
    }
    for (name, help, value) in [
        (
            "evoctf_results_unstored",
            "Results accepted and not yet stored (their reports are answered once they are).",
            s.coordinator.results_unstored(),
        ),
        (
            "evoctf_workers_connected",
            "Workers seen within a lease period.",
            s.coordinator.workers_connected(),
        ),
        (
            "evoctf_workers_known",
            "Workers joined and not forgotten (one that leaves without a word is forgotten two lease lengths on).",
            s.coordinator.workers_known(),
        ),
    ] {
        out.one(name, "gauge", help, value as u64);
    }
    if let Some((limit, _)) = s.coordinator.memory_limit() {
        out.one(
            "evoctf_memory_limit_bytes",
            "gauge",
            "The memory limit the runs' genomes are kept within (--memory-limit, or the memory cgroup's).",
            limit,
        );
    }
    c.generation_seconds.0.render(
        "evoctf_generation_duration_seconds",
        "Generations closed by this process, by how long they took from their queueing to their close.",
        &mut out.0,
    );
    c.report_seconds.0.render(
        "evoctf_report_duration_seconds",
        "Reports of results (a batch on protocol 4, a call on 3), by how long the coordinator took from their arrival to their answer: judged, and what they committed stored.",
        &mut out.0,
    );
    // The running runs, a series each.
    let runs = s.coordinator.progress_of_running().await?;
    let series: [(&str, &str, RunValue); 4] = [
        (
            "evoctf_run_generations_done",
            "Generations a running run has finished.",
            |r| Some(f64::from(r.generations_done)),
        ),
        (
            "evoctf_run_best_fitness",
            "The best fitness of a running run's latest generation (Fig. 5).",
            |r| r.best,
        ),
        (
            "evoctf_run_mean_fitness",
            "The mean fitness of a running run's latest generation.",
            |r| r.mean,
        ),
        (
            "evoctf_run_absolute_fitness",
            "A running run's latest absolute fitness: its champion's win rate against the knowledge-based controller.",
            |r| r.win_rate,
        ),
    ];
    for (name, help, value) in series {
        out.family(name, "gauge", help);
        for r in &runs {
            if let Some(v) = value(r) {
                out.sample(name, &[("run", &r.id.to_string())], v);
            }
        }
    }
    out.family(
        "evoctf_build_info",
        "gauge",
        "The coordinator's release, the engine new runs get, and its wire protocol.",
    );
    out.sample(
        "evoctf_build_info",
        &[
            ("version", proto::RELEASE),
            ("engine", &neural::Engine::FOR_NEW_RUNS.number().to_string()),
            ("protocol", &proto::PROTOCOL.to_string()),
        ],
        1,
    );
    super::process::write(&mut out);
    Ok(typed("text/plain; version=0.0.4; charset=utf-8", out.0))
}

/// A value of a running run's series, if it has one yet.
type RunValue = fn(&RunProgress) -> Option<f64>;

/// The text exposition format, written a family at a time.
#[derive(Debug, Default)]
pub(super) struct Exposition(pub(super) String);

impl Exposition {
    /// A family's header.
    pub(super) fn family(&mut self, name: &str, kind: &str, help: &str) {
        let help = help.replace('\\', "\\\\").replace('\n', "\\n");
        self.0
            .push_str(&format!("# HELP {name} {help}\n# TYPE {name} {kind}\n"));
    }

    /// A sample of the current family, with its labels.
    pub(super) fn sample(&mut self, name: &str, labels: &[(&str, &str)], value: impl Display) {
        self.0.push_str(name);
        if !labels.is_empty() {
            let pairs: Vec<String> = labels
                .iter()
                .map(|(k, v)| {
                    let v = v
                        .replace('\\', "\\\\")
                        .replace('"', "\\\"")
                        .replace('\n', "\\n");
                    format!("{k}=\"{v}\"")
                })
                .collect();
            self.0.push_str(&format!("{{{}}}", pairs.join(",")));
        }
        self.0.push_str(&format!(" {value}\n"));
    }

    /// A family of one sample without labels.
    pub(super) fn one(&mut self, name: &str, kind: &str, help: &str, value: impl Display) {
        self.family(name, kind, help);
        self.sample(name, &[], value);
    }
}

/// The workers list's body, for the schema: a page of workers beside how
/// many are connected now.
#[derive(utoipa::ToSchema)]
#[allow(dead_code)]
pub(super) struct WorkersPage {
    items: Vec<Value>,
    total: u64,
    /// The path and query of the next page, or null on the last.
    next: Option<String>,
    /// Workers connected now (of every page).
    connected: u64,
}
