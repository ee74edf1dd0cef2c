//! A background thread that computes only the newest request waiting: each request carries a
//! key (a hash or revision of what it was made from), older requests still queued are dropped
//! unseen, and each result goes back with its key, so the UI can tell a stale result from a
//! fresh one and never waits. The plots' series ([`super::series_job`]) and the smoothed
//! trajectory ([`super::smoothed`]) run on one each. No widget here: the thread wakes the UI
//! through the callback it is given.

use std::sync::mpsc::{self, Receiver, Sender};

/// The thread and its channels; the thread ends when this is dropped.
pub struct NewestJob<Request, Output> {
    requests: Sender<(u64, Request)>,
    results: Receiver<(u64, Output)>,
}

impl<Request: Send + 'static, Output: Send + 'static> NewestJob<Request, Output> {
    /// Starts the thread `name`, which answers each request with `compute` (which may keep
    /// state between requests, e.g. a cache); `wake` is called after each result is sent (a
    /// repaint request). Fails when the system refuses a thread.
    pub fn spawn(
        name: &str,
        mut compute: impl FnMut(Request) -> Output + Send + 'static,
        wake: impl Fn() + Send + 'static,
    ) -> std::io::Result<Self> {
        let (requests, inbox) = mpsc::channel::<(u64, Request)>();
        let (outbox, results) = mpsc::channel();
        std::thread::Builder::new()
            .name(name.into())
            .spawn(move || {
                while let Ok(mut next) = inbox.recv() {
                    // Only the newest request waiting counts: the ones it replaces are stale.
                    while let Ok(newer) = inbox.try_recv() {
                        next = newer;
                    }
                    let (key, request) = next;
                    if outbox.send((key, compute(request))).is_err() {
                        return;
                    }
                    wake();
                }
            })?;
        Ok(Self { requests, results })
    }

    /// Asks for the result of `request`, known by `key`.
    pub fn request(&self, key: u64, request: Request) {
        // The thread only stops when this job is dropped.
        let _ = self.requests.send((key, request));
    }

    /// The newest result finished since the last call, if any.
    pub fn latest(&self) -> Option<(u64, Output)> {
        self.results.try_iter().last()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::{Duration, Instant};

    #[test]
    fn results_come_back_with_their_keys_and_the_newest_last() {
        let job = NewestJob::spawn("test", |x: u32| x * 2, || {}).unwrap();
        job.request(1, 10);
        job.request(2, 20);
        let start = Instant::now();
        let mut last = None;
        while last.is_none_or(|(k, _)| k != 2) {
            assert!(start.elapsed() < Duration::from_secs(10), "no result");
            if let Some(r) = job.latest() {
                last = Some(r);
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        assert_eq!(last, Some((2, 40)));
    }
}
