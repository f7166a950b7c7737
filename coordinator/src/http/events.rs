//! Server-sent events: `generation` (a generation closed), `run` (a run
//! changed state), `replay` (a champion replay is stored) and `absolute`,
//! one JSON object per event.

use super::AppState;
use axum::extract::State;
use axum::response::sse::{Event, KeepAlive, Sse};

/// Server-sent events
///
/// One JSON object each, with a `type`: `generation` (a generation closed),
/// `run` (a state change), `deleted`, `rollback`, `replay` (a champion replay
/// is stored) and `absolute` (an absolute-fitness measurement finished).
#[utoipa::path(
    get,
    operation_id = "events_stream",
    path = "/api/events",
    tag = "meta",
    responses((status = 200, description = "an event stream that does not end", content_type = "text/event-stream"))
)]
pub(super) async fn stream(
    State(s): State<AppState>,
    headers: axum::http::HeaderMap,
) -> Sse<impl tokio_stream::Stream<Item = Result<Event, std::convert::Infallible>>> {
    use tokio_stream::StreamExt;
    let stream = tokio_stream::wrappers::BroadcastStream::new(s.coordinator.events.subscribe())
        // A watcher whose token or session is revoked, or whose session
        // ended, reads no further event: its stream ends.
        .take_while(move |_| s.may_read(&headers))
        .filter_map(|e| {
            // A lagging watcher skips what it missed; the page refetches anyway.
            let e = e.ok()?;
            Some(Ok(
                Event::default().data(serde_json::to_string(&e).unwrap_or_default())
            ))
        });
    Sse::new(stream).keep_alive(KeepAlive::default())
}
