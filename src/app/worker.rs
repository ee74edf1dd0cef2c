//! The tracking worker: one long-lived thread that runs tracking jobs
//! ([`crate::track::track`]) and single-frame refinements ([`crate::track::register`]) for the
//! app, so the window never waits on a registration. Commands go in over one channel, typed
//! [`TrackEvent`]s come back over a bounded one (generation updates are dropped when the UI
//! falls behind; results and the end of a run never are). Cancel raises a shared flag that the
//! optimiser reads every generation.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, Sender, SyncSender, TryRecvError, TrySendError};
use std::sync::{Arc, mpsc};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crate::drr::{BoneModel, DrrRenderer};
use crate::model::{Pose, Study};
use crate::track::preprocess::PreprocessOptions;
use crate::track::tracker::{FAIL_COST_PER_VIEW, load_frame};
use crate::track::{
    FrameResult, FrameStatus, RegistrationSettings, TrackContext, TrackError, TrackEvent, TrackJob,
    register, simultaneous_views, track,
};

/// Events buffered between the worker and the UI before generation updates are dropped.
const EVENT_CAPACITY: usize = 256;

/// What the worker is asked to do.
#[derive(Debug, Clone, PartialEq)]
pub enum WorkerCommand {
    /// Track bones over a frame range.
    Track(TrackJob),
    /// Register one bone in one frame from `start` (CT -> lab, mm) with a wide search.
    Refine {
        /// The bone.
        bone: String,
        /// The frame.
        frame: usize,
        /// Start pose.
        start: Pose,
    },
}

/// What the worker reads: shared with the overlay renderer and the UI.
#[derive(Clone)]
pub struct WorkerInputs {
    /// The study.
    pub study: Arc<Study>,
    /// A model for every bone of the study.
    pub models: Arc<BTreeMap<String, BoneModel>>,
    /// The DRR backend.
    pub renderer: Arc<dyn DrrRenderer>,
    /// Registration settings of ordinary frames.
    pub settings: RegistrationSettings,
}

/// The handle of the worker thread.
pub struct TrackWorker {
    commands: Option<Sender<(WorkerCommand, PreprocessOptions)>>,
    events: Receiver<TrackEvent>,
    cancel: Arc<AtomicBool>,
    busy: bool,
    thread: Option<JoinHandle<()>>,
}

impl TrackWorker {
    /// Starts the worker thread; `wake` is called after every event sent (to request a
    /// repaint of the window).
    pub fn spawn(inputs: WorkerInputs, wake: impl Fn() + Send + 'static) -> Self {
        let (cmd_tx, cmd_rx) = mpsc::channel::<(WorkerCommand, PreprocessOptions)>();
        let (ev_tx, ev_rx) = mpsc::sync_channel::<TrackEvent>(EVENT_CAPACITY);
        let cancel = Arc::new(AtomicBool::new(false));
        let flag = Arc::clone(&cancel);
        let thread = std::thread::Builder::new()
            .name("biplane-tracker".into())
            .spawn(move || {
                let send = |e: TrackEvent| {
                    deliver(&ev_tx, e);
                    wake();
                };
                for (command, preprocess) in cmd_rx {
                    let outcome = run(&inputs, &command, preprocess, &flag, &mut |e| send(e));
                    if let Err(e) = outcome {
                        send(TrackEvent::Finished {
                            cancelled: false,
                            error: Some(e.to_string()),
                        });
                    }
                }
            })
            .ok();
        Self {
            commands: Some(cmd_tx),
            events: ev_rx,
            cancel,
            busy: false,
            thread,
        }
    }

    /// Starts `command`, on frames pre-processed by `preprocess` (the project's options),
    /// unless a run is in progress; returns whether it was started.
    pub fn start(&mut self, command: WorkerCommand, preprocess: PreprocessOptions) -> bool {
        if self.busy {
            return false;
        }
        self.cancel.store(false, Ordering::Relaxed);
        let sent = self
            .commands
            .as_ref()
            .is_some_and(|c| c.send((command, preprocess)).is_ok());
        self.busy = sent;
        sent
    }

    /// Asks the run in progress to stop (within one optimiser generation).
    pub fn cancel(&self) {
        self.cancel.store(true, Ordering::Relaxed);
    }

    /// Whether a run is in progress (until its `Finished` event has been taken).
    pub fn is_busy(&self) -> bool {
        self.busy
    }

    /// The events that have arrived, taken for at most `budget` so the UI frame stays short.
    pub fn take_events(&mut self, budget: Duration) -> Vec<TrackEvent> {
        let started = Instant::now();
        let mut out = Vec::new();
        while started.elapsed() < budget {
            match self.events.try_recv() {
                Ok(e) => {
                    if matches!(e, TrackEvent::Finished { .. }) {
                        self.busy = false;
                    }
                    out.push(e);
                }
                Err(TryRecvError::Empty) => break,
                Err(TryRecvError::Disconnected) => {
                    if self.busy {
                        self.busy = false;
                        out.push(TrackEvent::Finished {
                            cancelled: false,
                            error: Some("the tracking thread stopped".into()),
                        });
                    }
                    break;
                }
            }
        }
        out
    }
}

impl Drop for TrackWorker {
    fn drop(&mut self) {
        self.cancel();
        // Closing the command channel ends the thread's loop once the current run stops.
        self.commands = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Sends `e`, dropping a generation update when the UI is behind (the next one supersedes it)
/// and waiting for room otherwise.
fn deliver(tx: &SyncSender<TrackEvent>, e: TrackEvent) {
    match tx.try_send(e) {
        Ok(()) | Err(TrySendError::Disconnected(_)) => {}
        Err(TrySendError::Full(TrackEvent::Generation { .. })) => {}
        Err(TrySendError::Full(e)) => {
            let _ = tx.send(e);
        }
    }
}

/// Runs one command on frames pre-processed by `preprocess`, sending its events.
fn run(
    inputs: &WorkerInputs,
    command: &WorkerCommand,
    preprocess: PreprocessOptions,
    cancel: &AtomicBool,
    on_event: &mut dyn FnMut(TrackEvent),
) -> Result<(), TrackError> {
    let ctx = TrackContext::new(
        &inputs.study,
        &inputs.models,
        inputs.renderer.as_ref(),
        &inputs.settings,
        preprocess,
    );
    match command {
        WorkerCommand::Track(job) => track(&ctx, job, cancel, on_event).map(|_| ()),
        WorkerCommand::Refine { bone, frame, start } => {
            let model = inputs
                .models
                .get(bone)
                .ok_or_else(|| TrackError::Setup(format!("no model for bone {bone:?}")))?;
            on_event(TrackEvent::Started { total: 1 });
            let started = Instant::now();
            let images = load_frame(&ctx, *frame)?;
            let views = simultaneous_views(inputs.study.views.iter().map(|v| &v.camera), &images);
            let reg = register(
                model,
                ctx.renderer,
                &views,
                *start,
                &inputs.settings.wide(),
                Some(cancel),
                &mut |best_cost| {
                    on_event(TrackEvent::Generation {
                        bone: bone.clone(),
                        frame: *frame,
                        best_cost,
                    })
                },
            )?;
            if !reg.cancelled {
                let failed =
                    !reg.cost.is_finite() || reg.cost > FAIL_COST_PER_VIEW * reg.views as f64;
                on_event(TrackEvent::FrameDone {
                    bone: bone.clone(),
                    result: FrameResult {
                        frame: *frame,
                        pose: reg.pose,
                        cost: reg.cost,
                        evaluations: reg.evaluations,
                        ms: started.elapsed().as_secs_f64() * 1e3,
                        status: if failed {
                            FrameStatus::Failed
                        } else {
                            FrameStatus::Converged
                        },
                        doubt: None,
                        uncertainty: None,
                    },
                });
            }
            on_event(TrackEvent::Finished {
                cancelled: reg.cancelled,
                error: None,
            });
            Ok(())
        }
    }
}
