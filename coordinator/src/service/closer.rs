//! The thread that closes generations.
//!
//! A close (fitness, statistics, breeding and hashing the offspring,
//! planning the next generation and its exhibitions, queuing it) is the
//! coordinator's one long computation. It runs on a thread of its own
//! ([`crate::threads::CLOSE`]) with a runtime of its own, so that the
//! threads that serve the workers never wait behind it, and so that its CPU
//! time is that thread's, counted by the kernel, not a wall time that also
//! holds every report served meanwhile. Its writes go to the store's one
//! writer connection like every write (their CPU is that thread's).

use super::error::EngineError;
use std::future::Future;
use std::time::Duration;

/// The close's thread and its runtime; the thread ends when this is
/// dropped (with the coordinator).
#[derive(Debug)]
pub(super) struct Closer {
    handle: tokio::runtime::Handle,
    /// The thread's id, by which its CPU time is read (`None`: not on
    /// Linux).
    tid: Option<u32>,
    /// Dropped with the closer: the thread's runtime stops and the thread
    /// ends.
    _stop: tokio::sync::oneshot::Sender<()>,
}

impl Closer {
    /// Starts the thread.
    pub(super) fn start() -> Result<Closer, EngineError> {
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let (ready, started) = std::sync::mpsc::channel();
        std::thread::Builder::new()
            .name(crate::threads::CLOSE.into())
            .spawn(move || {
                let runtime = match tokio::runtime::Builder::new_current_thread()
                    .enable_all()
                    .build()
                {
                    Ok(runtime) => runtime,
                    Err(e) => {
                        let _ = ready.send(Err(e.to_string()));
                        return;
                    }
                };
                let _ = ready.send(Ok((runtime.handle().clone(), crate::threads::this_id())));
                // Until the closer is dropped (a close in flight when it
                // is is dropped with the runtime, as it would have been
                // with the coordinator's).
                let _ = runtime.block_on(stopped);
            })
            .map_err(|e| {
                EngineError::Unavailable(format!("cannot start the close's thread: {e}"))
            })?;
        let (handle, tid) = started
            .recv()
            .map_err(|_| EngineError::Unavailable("the close's thread ended at once".into()))?
            .map_err(|e| {
                EngineError::Unavailable(format!("cannot start the close's runtime: {e}"))
            })?;
        Ok(Closer {
            handle,
            tid,
            _stop: stop,
        })
    }

    /// Runs `work` on the close's thread and waits for it. Dropping the
    /// wait stops the work at its next await, as if it had run here.
    pub(super) async fn run<T: Send + 'static>(
        &self,
        work: impl Future<Output = Result<T, EngineError>> + Send + 'static,
    ) -> Result<T, EngineError> {
        let mut task = Abort(self.handle.spawn(work));
        match (&mut task.0).await {
            Ok(out) => out,
            Err(e) => Err(EngineError::Broken(format!(
                "the close's thread lost its work: {e}"
            ))),
        }
    }

    /// The CPU time of the close's thread since it started (`None`: not
    /// on Linux).
    pub(super) fn cpu(&self) -> Option<Duration> {
        crate::threads::of(self.tid?)
    }
}

/// A task that is aborted when its waiter drops it.
struct Abort<T>(tokio::task::JoinHandle<T>);

impl<T> Drop for Abort<T> {
    fn drop(&mut self) {
        self.0.abort();
    }
}
