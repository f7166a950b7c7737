//! A worker's game threads: `threads` OS threads kept for the worker's
//! life, taking games from one queue. A batch is shared out game by game as
//! threads come free (a long game never holds up the others), a thread
//! stays warm from one game to the next, and the async runtime's threads
//! only ever do protocol work.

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
    /// thread panicked: a bug).
    pub fn run<T, F>(&self, tasks: Vec<F>) -> impl Future<Output = Option<Vec<T>>> + use<T, F>
    where
        T: Send + 'static,
        F: FnOnce() -> T + Send + 'static,
    {
        let n = tasks.len();
        let (done, mut results) = tokio::sync::mpsc::unbounded_channel();
        let mut queued = true;
        for (i, task) in tasks.into_iter().enumerate() {
            let done = done.clone();
            let job: Job = Box::new(move || {
                let _ = done.send((i, task()));
            });
            queued &= self.queue.send(job).is_ok();
        }
        drop(done);
        async move {
            if !queued {
                return None;
            }
            let mut out: Vec<Option<T>> = (0..n).map(|_| None).collect();
            for _ in 0..n {
                let (i, r) = results.recv().await?;
                out[i] = Some(r);
            }
            out.into_iter().collect()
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

    #[tokio::test]
    async fn a_panicking_task_is_reported_not_hung() {
        let games = GameThreads::start(1).unwrap();
        let tasks: Vec<Box<dyn FnOnce() -> u32 + Send>> =
            vec![Box::new(|| 1), Box::new(|| panic!("a bug")), Box::new(|| 3)];
        assert_eq!(games.run(tasks).await, None);
    }
}
