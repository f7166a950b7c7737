//! Operations: liveness, the workers, Prometheus metrics.

use super::openapi::{ListErrors, PageParams};
use super::{ApiError, ApiQuery, AppState, Listed, Page, typed};
use axum::Json;
use axum::extract::{OriginalUri, State};
use axum::response::Response;
use serde_json::{Value, json};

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
/// the credential it joined with (`credential`, null for the shared token)
/// and how many of its results another worker agreed with (`agreed`, in
/// this process; null for a worker of an earlier one).
#[utoipa::path(
    get,
    operation_id = "metrics_workers",
    path = "/api/workers",
    tag = "workers",
    params(PageParams),
    responses(
        (status = 200, description = "a page of workers ({items, total, next}), and how many are connected (`connected`)"),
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
        let (credential, agreed) = s.coordinator.standing_of(&w.id);
        let mut v = serde_json::to_value(&w).unwrap_or(Value::Null);
        v["trust"] = json!(trust);
        v["credential"] = json!(credential);
        v["agreed"] = json!(agreed);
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
    let generations = c.generations.load(Relaxed);
    let mean = if generations > 0 {
        c.generation_ms.load(Relaxed) as f64 / generations as f64 / 1000.0
    } else {
        0.0
    };
    let metrics: [(&str, &str, &str, String); 20] = [
        (
            "evoctf_games_total",
            "counter",
            "Game results accepted.",
            c.games_accepted.load(Relaxed).to_string(),
        ),
        (
            "evoctf_duplicate_results_total",
            "counter",
            "Duplicate results that agreed.",
            c.duplicates.load(Relaxed).to_string(),
        ),
        (
            "evoctf_determinism_violations_total",
            "counter",
            "Duplicate results that disagreed.",
            c.violations.load(Relaxed).to_string(),
        ),
        (
            "evoctf_rejected_results_total",
            "counter",
            "Results rejected.",
            c.rejected.load(Relaxed).to_string(),
        ),
        (
            "evoctf_results_verified_total",
            "counter",
            "Results two workers agreed on (untrusted workers' results, and checks).",
            tally.verified.to_string(),
        ),
        (
            "evoctf_check_plays_total",
            "counter",
            "Games played again to check a result (the cost of verification).",
            tally.check_plays.to_string(),
        ),
        (
            "evoctf_checks_pending",
            "gauge",
            "Checks of accepted results not settled yet.",
            s.coordinator.checks_pending().to_string(),
        ),
        (
            "evoctf_workers_quarantined_total",
            "counter",
            "Workers quarantined by this process (their results disagreed with the majority).",
            tally.quarantined.to_string(),
        ),
        (
            "evoctf_rollbacks_total",
            "counter",
            "Runs sent back to an earlier generation because a quarantined worker's results fed it.",
            c.rollbacks.load(Relaxed).to_string(),
        ),
        (
            "evoctf_storage_retries_failed_total",
            "counter",
            "Tries to write again while the database's disk was full that failed (one about every 500 ms while it is).",
            c.storage_retries_failed.load(Relaxed).to_string(),
        ),
        (
            "evoctf_leases_expired_total",
            "counter",
            "Leases that expired.",
            c.leases_expired.load(Relaxed).to_string(),
        ),
        (
            "evoctf_backup_copies_total",
            "counter",
            "Copies of a game another worker holds, lent to an idle worker at a generation's end (the first result settles it).",
            s.coordinator.backups_lent().to_string(),
        ),
        (
            "evoctf_leases_outstanding",
            "gauge",
            "Games leased and not yet reported.",
            s.coordinator.leases_outstanding().to_string(),
        ),
        (
            "evoctf_results_unstored",
            "gauge",
            "Results accepted and not yet stored (their reports are answered once they are).",
            s.coordinator.results_unstored().to_string(),
        ),
        (
            "evoctf_workers_connected",
            "gauge",
            "Workers seen within a lease period.",
            s.coordinator.workers_connected().to_string(),
        ),
        (
            "evoctf_workers_known",
            "gauge",
            "Workers joined and not forgotten (one that leaves without a word is forgotten two lease lengths on).",
            s.coordinator.workers_known().to_string(),
        ),
        (
            "evoctf_generations_total",
            "counter",
            "Generations closed by this process.",
            generations.to_string(),
        ),
        (
            "evoctf_close_seconds_total",
            "counter",
            "Time spent closing generations (fitness, breeding, hashing, storing the next) by this process.",
            (c.close_us.load(Relaxed) as f64 / 1e6).to_string(),
        ),
        (
            "evoctf_generation_duration_seconds_mean",
            "gauge",
            "Mean generation duration in this process.",
            mean.to_string(),
        ),
        (
            "evoctf_games_per_second",
            "gauge",
            "Results accepted per second over the last minute.",
            s.coordinator.games_per_second().to_string(),
        ),
    ];
    let mut out = String::new();
    for (name, kind, help, value) in metrics {
        out.push_str(&format!(
            "# HELP {name} {help}\n# TYPE {name} {kind}\n{name} {value}\n"
        ));
    }
    Ok(typed("text/plain; version=0.0.4", out))
}
