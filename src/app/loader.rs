//! A study load on its own thread and the state the UI polls each frame: progress messages,
//! then the result. A loader that panics, or whose thread ends without sending a result,
//! becomes an [`AppError`], never an endless "loading".

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::mpsc::{self, Receiver, TryRecvError};

use super::AppError;

/// What the loader thread reports.
enum LoadEvent<T> {
    Progress(String, f32),
    Done(Box<Result<T, AppError>>),
}

/// A load in progress: what is loaded, the last progress report, and the channel from the
/// loader thread.
pub(super) struct Loading<T> {
    /// What is being opened, for the progress window ("the demo study", a path).
    pub what: String,
    /// The last progress message.
    pub message: String,
    /// The last progress fraction in [0, 1].
    pub fraction: f32,
    events: Receiver<LoadEvent<T>>,
}

impl<T: Send + 'static> Loading<T> {
    /// Runs `job` on a new thread, which reports progress through the callback it is given
    /// and repaints `ctx` after each report; a panic in `job` is caught and becomes its error.
    pub fn spawn(
        what: String,
        ctx: egui::Context,
        job: impl FnOnce(&mut dyn FnMut(&str, f32)) -> Result<T, AppError> + Send + 'static,
    ) -> Result<Self, AppError> {
        let (tx, rx) = mpsc::channel();
        let title = what.clone();
        std::thread::Builder::new()
            .name("biplane-loader".into())
            .spawn(move || {
                let progress_tx = tx.clone();
                let progress_ctx = ctx.clone();
                let mut progress = move |msg: &str, f: f32| {
                    // The UI may have stopped waiting (a newer load); nothing to tell then.
                    let _ = progress_tx.send(LoadEvent::Progress(msg.to_string(), f));
                    progress_ctx.request_repaint();
                };
                let result = catch_unwind(AssertUnwindSafe(|| job(&mut progress)))
                    .unwrap_or_else(|payload| Err(panicked(&title, payload.as_ref())));
                let _ = tx.send(LoadEvent::Done(Box::new(result)));
                ctx.request_repaint();
            })
            .map_err(|e| AppError {
                title: "Could not start loading".into(),
                file: None,
                reason: e.to_string(),
            })?;
        Ok(Self::waiting_on(what, rx))
    }
}

impl<T> Loading<T> {
    /// A load that waits on `events`.
    fn waiting_on(what: String, events: Receiver<LoadEvent<T>>) -> Self {
        Self {
            what,
            message: "starting".into(),
            fraction: 0.0,
            events,
        }
    }

    /// Takes the reports sent so far: the result once there is one (an error when the loader
    /// thread went away without one), else `None` with the progress updated.
    pub fn poll(&mut self) -> Option<Result<T, AppError>> {
        loop {
            match self.events.try_recv() {
                Ok(LoadEvent::Progress(m, f)) => {
                    self.message = m;
                    self.fraction = f;
                }
                Ok(LoadEvent::Done(r)) => return Some(*r),
                Err(TryRecvError::Empty) => return None,
                Err(TryRecvError::Disconnected) => return Some(Err(self.vanished())),
            }
        }
    }

    /// The error of a loader thread that ended without a result.
    fn vanished(&self) -> AppError {
        AppError {
            title: format!("Loading {} failed", self.what),
            file: None,
            reason: format!(
                "the loader stopped without a result (last step: {})",
                self.message
            ),
        }
    }
}

/// The error of a loader that panicked with `payload` while opening `what`.
fn panicked(what: &str, payload: &(dyn std::any::Any + Send)) -> AppError {
    let message = payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "no message".into());
    AppError {
        title: format!("Loading {what} failed"),
        file: None,
        reason: format!("the loader crashed (a bug; please report it): {message}"),
    }
}

#[cfg(test)]
mod tests {
    use std::time::{Duration, Instant};

    use super::*;
    use crate::app::{BiplaneApp, StudySource};

    /// Polls `loading` until it gives a result (at most 10 s).
    fn wait<T>(loading: &mut Loading<T>) -> Result<T, AppError> {
        let start = Instant::now();
        loop {
            if let Some(r) = loading.poll() {
                return r;
            }
            assert!(start.elapsed() < Duration::from_secs(10), "no result");
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    #[test]
    fn a_result_arrives_after_progress() {
        let mut l = Loading::spawn("x".into(), egui::Context::default(), |p| {
            p("halfway", 0.5);
            Ok(7)
        })
        .expect("spawned");
        assert_eq!(wait(&mut l), Ok(7));
        assert_eq!((l.message.as_str(), l.fraction), ("halfway", 0.5));
    }

    #[test]
    fn a_panicking_loader_is_an_error() {
        let mut l = Loading::<()>::spawn("the study".into(), egui::Context::default(), |p| {
            p("reading", 0.2);
            panic!("boom in the loader")
        })
        .expect("spawned");
        let e = wait(&mut l).expect_err("an error");
        assert_eq!(e.title, "Loading the study failed");
        assert!(e.reason.contains("boom in the loader"), "{e:?}");
    }

    #[test]
    fn a_dropped_sender_is_an_error() {
        let (tx, rx) = mpsc::channel::<LoadEvent<()>>();
        tx.send(LoadEvent::Progress("building bone models".into(), 0.8))
            .expect("sent");
        drop(tx);
        let mut l = Loading::waiting_on("s.json".into(), rx);
        let e = l.poll().expect("a result").expect_err("an error");
        assert!(e.reason.contains("without a result"), "{e:?}");
        assert!(e.reason.contains("building bone models"), "{e:?}");
    }

    /// The app's window shows a crashed load in its error panel and stops showing "Loading".
    #[test]
    fn the_app_shows_a_crashed_load() {
        use egui_kittest::kittest::Queryable as _;
        let mut h = egui_kittest::Harness::builder().build_ui_state(
            |ui, app: &mut Option<BiplaneApp>| {
                if let Some(app) = app {
                    app.show(ui);
                }
            },
            None,
        );
        let ctx = h.ctx.clone();
        let mut app = BiplaneApp::new(&ctx, StudySource::Empty);
        app.start_job("the study".into(), |_| panic!("boom in the loader"));
        *h.state_mut() = Some(app);
        let start = Instant::now();
        while h.state().as_ref().is_some_and(BiplaneApp::is_loading) {
            assert!(start.elapsed() < Duration::from_secs(10), "still loading");
            h.step();
            std::thread::sleep(Duration::from_millis(5));
        }
        h.step();
        assert!(h.query_by_label("Opening the study").is_none());
        h.get_by_label_contains("boom in the loader");
        h.get_by_label("Loading the study failed");
    }
}
