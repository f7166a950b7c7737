//! Server-sent events: `generation` (a generation closed), `run` (a run
//! changed state), `replay` (a champion replay is stored) and `absolute`,
//! one JSON object per event.

use super::AppState;
use axum::extract::State;
use axum::response::sse::{Event, KeepAlive, Sse};

pub(super) async fn stream(
    State(s): State<AppState>,
) -> Sse<impl tokio_stream::Stream<Item = Result<Event, std::convert::Infallible>>> {
    use tokio_stream::StreamExt;
    let stream = tokio_stream::wrappers::BroadcastStream::new(s.coordinator.events.subscribe())
        .filter_map(|e| {
            // A lagging watcher skips what it missed; the page refetches anyway.
            let e = e.ok()?;
            Some(Ok(
                Event::default().data(serde_json::to_string(&e).unwrap_or_default())
            ))
        });
    Sse::new(stream).keep_alive(KeepAlive::default())
}
