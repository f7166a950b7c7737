//! A worker's game threads: `threads` OS threads kept for the worker's
//! life, taking games from one queue. A batch is shared out game by game as
//! threads come free (a long game never holds up the others), a thread
//! stays warm from one game to the next, and the async runtime's threads
//! only ever do protocol work.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};

type Job = Box<dyn FnOnce() + Send>;

#[derive(Debug)]
pub struct GameThreads {
    queue: mpsc::Sender<Job>,
    threads: usize,
}

impl GameThreads {
    pub fn start(threads: usize) -> std::io::Result<GameThreads> {
        let threads = threads.max(1);
        let (queue, jobs) = mpsc::channel::<Job>();
        let jobs = Arc::new(Mutex::new(jobs));
        for i in 0..threads {
            let jobs = jobs.clone();
            std::thread::Builder::new()
                .name(format!("game-{i}"))
                .spawn(move || {
                    loop {
                        // One thread waits on the queue at a time; the lock
                        // is released before the game is played.
                        let job = match jobs.lock() {
                            Ok(queue) => queue.recv(),
                            Err(_) => return,
                        };
                        match job {
                            Ok(job) => job(),
                            // The worker is gone.
                            Err(_) => return,
                        }
                    }
                })?;
        }
        Ok(GameThreads { queue, threads })
    }

    pub fn threads(&self) -> usize {
        self.threads
    }

    /// Starts every task on the game threads at once; the future gives the
    /// results in task order, or `None` if a task did not finish (a game
    /// thread panicked: a bug). The async side is woken once, when the last
    /// task is done, not once a game: on a busy machine every wake-up takes
    /// a core from a game.
    pub fn run<T, F>(&self, tasks: Vec<F>) -> impl Future<Output = Option<Vec<T>>> + use<T, F>
    where
        T: Send + 'static,
        F: FnOnce() -> T + Send + 'static,
    {
        let n = tasks.len();
        let (done, finished) = tokio::sync::oneshot::channel();
        // Held by the tasks only: if one never finishes, the last to go
        // drops the sender, and the future sees it.
        let batch = Arc::new(Batch {
            results: Mutex::new((0..n).map(|_| None).collect()),
            left: AtomicUsize::new(n),
            done: Mutex::new(Some(done)),
        });
        let mut queued = true;
        for (i, task) in tasks.into_iter().enumerate() {
            let batch = batch.clone();
            let job: Job = Box::new(move || batch.finish(i, task()));
            queued &= self.queue.send(job).is_ok();
        }
        if n == 0 {
            batch.send();
        }
        drop(batch);
        async move {
            if !queued {
                return None;
            }
            finished.await.ok()?.into_iter().collect()
        }
    }
}

/// Where games played one by one leave their results ([`GameThreads::play`]):
/// the async side takes what is there when it is woken, so a burst of
/// results that finish together costs one wake-up, not one a game.
#[derive(Debug)]
pub struct Sink<T> {
    items: Mutex<Vec<T>>,
    notify: tokio::sync::Notify,
}

impl<T> Default for Sink<T> {
    fn default() -> Sink<T> {
        Sink {
            items: Mutex::new(Vec::new()),
            notify: tokio::sync::Notify::new(),
        }
    }
}

impl<T> Sink<T> {
    fn put(&self, item: T) {
        let first = match self.items.lock() {
            Ok(mut items) => {
                items.push(item);
                items.len() == 1
            }
            Err(_) => false,
        };
        // One wake-up while results wait to be taken.
        if first {
            self.notify.notify_one();
        }
    }

    /// Everything there now.
    pub fn take(&self) -> Vec<T> {
        self.items
            .lock()
            .map(|mut items| std::mem::take(&mut *items))
            .unwrap_or_default()
    }

    /// Resolves when something was put since the last take (at once if
    /// something is there).
    pub async fn ready(&self) {
        if self.items.lock().is_ok_and(|items| !items.is_empty()) {
            return;
        }
        self.notify.notified().await;
    }
}

impl GameThreads {
    /// Plays `task` on a game thread; its result goes to `sink`. `false` if
    /// the game threads are gone.
    pub fn play<T, F>(&self, task: F, sink: &Arc<Sink<T>>) -> bool
    where
        T: Send + 'static,
        F: FnOnce() -> T + Send + 'static,
    {
        let sink = Arc::clone(sink);
        self.queue.send(Box::new(move || sink.put(task()))).is_ok()
    }
}

/// The results of one batch as its tasks finish.
struct Batch<T> {
    results: Mutex<Vec<Option<T>>>,
    left: AtomicUsize,
    done: Mutex<Option<tokio::sync::oneshot::Sender<Vec<Option<T>>>>>,
}

impl<T> Batch<T> {
    fn finish(&self, i: usize, result: T) {
        if let Ok(mut results) = self.results.lock() {
            results[i] = Some(result);
        }
        if self.left.fetch_sub(1, Ordering::AcqRel) == 1 {
            self.send();
        }
    }

    fn send(&self) {
        let results = self
            .results
            .lock()
            .map(|mut r| std::mem::take(&mut *r))
            .unwrap_or_default();
        if let Some(done) = self.done.lock().ok().and_then(|mut d| d.take()) {
            let _ = done.send(results);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn results_come_back_in_task_order_from_every_thread() {
        let games = GameThreads::start(3).unwrap();
        let tasks: Vec<_> = (0..50u64)
            .map(|i| {
                move || {
                    // Uneven lengths, so tasks finish out of order.
                    std::thread::sleep(std::time::Duration::from_micros((50 - i) * 20));
                    (i * i, std::thread::current().name().map(str::to_string))
                }
            })
            .collect();
        let out = games.run(tasks).await.unwrap();
        assert_eq!(
            out.iter().map(|(v, _)| *v).collect::<Vec<_>>(),
            (0..50u64).map(|i| i * i).collect::<Vec<_>>()
        );
        let mut names: Vec<_> = out.into_iter().filter_map(|(_, n)| n).collect();
        names.sort();
        names.dedup();
        assert!(names.iter().all(|n| n.starts_with("game-")), "{names:?}");
        assert!(names.len() > 1, "the work is shared: {names:?}");
    }

    #[test]
    fn batch_after_batch_none_is_lost() {
        // On a single-threaded runtime, as in the worker.
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap();
        rt.block_on(async {
            let games = GameThreads::start(1).unwrap();
            for i in 0..5000u64 {
                let tasks: Vec<_> = (0..i % 3 + 1).map(|j| move || i + j).collect();
                let done =
                    tokio::time::timeout(std::time::Duration::from_secs(10), games.run(tasks))
                        .await
                        .expect("a batch never finished");
                assert_eq!(done, Some((0..i % 3 + 1).map(|j| i + j).collect()));
            }
        });
    }

    #[tokio::test]
    async fn games_played_one_by_one_leave_every_result_in_the_sink() {
        let games = GameThreads::start(2).unwrap();
        let sink = Arc::new(Sink::default());
        for i in 0..200u64 {
            assert!(games.play(move || i * 2, &sink));
        }
        let mut got = Vec::new();
        while got.len() < 200 {
            tokio::time::timeout(std::time::Duration::from_secs(10), sink.ready())
                .await
                .expect("results come");
            got.extend(sink.take());
        }
        got.sort_unstable();
        assert_eq!(got, (0..200u64).map(|i| i * 2).collect::<Vec<_>>());
    }

    #[tokio::test]
    async fn an_empty_batch_is_done_at_once() {
        let games = GameThreads::start(1).unwrap();
        let none: Vec<fn() -> u8> = Vec::new();
        assert_eq!(games.run(none).await, Some(vec![]));
    }

    #[tokio::test]
    async fn a_panicking_task_is_reported_not_hung() {
        let games = GameThreads::start(1).unwrap();
        let tasks: Vec<Box<dyn FnOnce() -> u32 + Send>> =
            vec![Box::new(|| 1), Box::new(|| panic!("a bug")), Box::new(|| 3)];
        assert_eq!(games.run(tasks).await, None);
    }
}
