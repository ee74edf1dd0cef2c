//! The tracking worker: one long-lived thread that runs tracking jobs
//! ([`crate::track::track`]), single-frame refinements ([`crate::track::register`]) and
//! first-pose searches ([`crate::track::init::run::FrameSearch`]) for the app, so the window
//! never waits on a registration. Commands go in over one channel, typed [`WorkerEvent`]s come
//! back over a bounded one (generation and search progress updates are dropped when the UI
//! falls behind; results and the end of a run never are). Cancel raises a shared flag that the
//! optimiser and the search read every generation.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, Sender, SyncSender, TryRecvError, TrySendError};
use std::sync::{Arc, mpsc};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crate::drr::{BoneModel, DrrRenderer};
use crate::model::{Pose, Study};
use crate::track::context::load_frame;
use crate::track::init::run::{FrameSearch, largest_first, load_search_frame};
use crate::track::init::side_by_side::end_to_end_pairs;
use crate::track::init::{Clicks, Found, InitOptions};
use crate::track::preprocess::PreprocessOptions;
use crate::track::tracker::FAIL_COST_PER_VIEW;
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
    /// Find bones' poses in one frame without a start pose.
    FindPose(FindPoseJob),
}

/// A first-pose search of one or more bones in one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct FindPoseJob {
    /// The bones, searched largest first ([`largest_first`]); each one found is modelled at
    /// its best pose in the DRRs of the next.
    pub bones: Vec<String>,
    /// The frame.
    pub frame: usize,
    /// Other bones at their poses in the frame, modelled in every DRR.
    pub fixed: Vec<(String, Pose)>,
    /// Clicks on the bone (one bone only).
    pub clicks: Clicks,
    /// Search options.
    pub options: InitOptions,
}

/// What the worker reports.
#[derive(Debug, Clone, PartialEq)]
pub enum WorkerEvent {
    /// Tracking and refinement events, and the end of every run.
    Track(TrackEvent),
    /// A pose search advanced.
    Searching {
        /// The bone searched.
        bone: String,
        /// The search's stage ("searching", "refining", "registering").
        stage: String,
        /// Fraction of this bone's search done.
        fraction: f32,
    },
    /// A pose search found a bone's candidates.
    Found {
        /// The bone.
        bone: String,
        /// The frame.
        frame: usize,
        /// Its distinct candidates, best first.
        found: Found,
        /// Warnings on its best pose against the other bones' (fixed or found before it):
        /// side-by-side bones whose long axes it puts far apart ([`end_to_end_pairs`]).
        warnings: Vec<String>,
    },
}

impl WorkerEvent {
    /// Whether this ends the run.
    fn is_finished(&self) -> bool {
        matches!(self, Self::Track(TrackEvent::Finished { .. }))
    }

    /// A progress update that a later one supersedes (dropped when the UI is behind).
    fn is_progress(&self) -> bool {
        matches!(
            self,
            Self::Track(TrackEvent::Generation { .. }) | Self::Searching { .. }
        )
    }

    /// The end of a run stopped by `error`.
    fn failed(error: String) -> Self {
        Self::Track(TrackEvent::Finished {
            cancelled: false,
            error: Some(error),
        })
    }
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
    events: Receiver<WorkerEvent>,
    cancel: Arc<AtomicBool>,
    busy: bool,
    thread: Option<JoinHandle<()>>,
}

impl TrackWorker {
    /// Starts the worker thread; `wake` is called after every event sent (to request a
    /// repaint of the window).
    pub fn spawn(inputs: WorkerInputs, wake: impl Fn() + Send + 'static) -> Self {
        let (cmd_tx, cmd_rx) = mpsc::channel::<(WorkerCommand, PreprocessOptions)>();
        let (ev_tx, ev_rx) = mpsc::sync_channel::<WorkerEvent>(EVENT_CAPACITY);
        let cancel = Arc::new(AtomicBool::new(false));
        let flag = Arc::clone(&cancel);
        let thread = std::thread::Builder::new()
            .name("biplane-tracker".into())
            .spawn(move || {
                let send = |e: WorkerEvent| {
                    deliver(&ev_tx, e);
                    wake();
                };
                for (command, preprocess) in cmd_rx {
                    let outcome = run(&inputs, &command, preprocess, &flag, &send);
                    if let Err(e) = outcome {
                        send(WorkerEvent::failed(e.to_string()));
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
    pub fn take_events(&mut self, budget: Duration) -> Vec<WorkerEvent> {
        let started = Instant::now();
        let mut out = Vec::new();
        while started.elapsed() < budget {
            match self.events.try_recv() {
                Ok(e) => {
                    if e.is_finished() {
                        self.busy = false;
                    }
                    out.push(e);
                }
                Err(TryRecvError::Empty) => break,
                Err(TryRecvError::Disconnected) => {
                    if self.busy {
                        self.busy = false;
                        out.push(WorkerEvent::failed("the tracking thread stopped".into()));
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

/// Sends `e`, dropping a progress update when the UI is behind (the next one supersedes it)
/// and waiting for room otherwise.
fn deliver(tx: &SyncSender<WorkerEvent>, e: WorkerEvent) {
    match tx.try_send(e) {
        Ok(()) | Err(TrySendError::Disconnected(_)) => {}
        Err(TrySendError::Full(e)) if e.is_progress() => {}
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
    send: &dyn Fn(WorkerEvent),
) -> Result<(), TrackError> {
    let on_event = &mut |e: TrackEvent| send(WorkerEvent::Track(e));
    let context = || {
        TrackContext::new(
            &inputs.study,
            &inputs.models,
            inputs.renderer.as_ref(),
            &inputs.settings,
            preprocess,
        )
    };
    match command {
        WorkerCommand::Track(job) => track(&context(), job, cancel, on_event).map(|_| ()),
        WorkerCommand::Refine { bone, frame, start } => {
            let model = inputs
                .models
                .get(bone)
                .ok_or_else(|| TrackError::Setup(format!("no model for bone {bone:?}")))?;
            on_event(TrackEvent::Started { total: 1 });
            let started = Instant::now();
            let ctx = context();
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
        WorkerCommand::FindPose(job) => find_poses(inputs, job, preprocess, cancel, send),
    }
}

/// Runs the pose search `job` on the study's frame, with the app's bone models, sending each
/// bone's candidates as it is found.
fn find_poses(
    inputs: &WorkerInputs,
    job: &FindPoseJob,
    preprocess: PreprocessOptions,
    cancel: &AtomicBool,
    send: &dyn Fn(WorkerEvent),
) -> Result<(), TrackError> {
    let model = |bone: &str| {
        inputs
            .models
            .get(bone)
            .ok_or_else(|| TrackError::Setup(format!("no model for bone {bone:?}")))
    };
    let mut bones = job.bones.clone();
    largest_first(&mut bones, &inputs.models);
    let order = bones
        .iter()
        .map(|b| Ok((b.as_str(), model(b)?)))
        .collect::<Result<Vec<_>, TrackError>>()?;
    // The bones placed so far in the frame, named: those fixed, then those found.
    let mut placed = job
        .fixed
        .iter()
        .map(|(b, pose)| Ok((b.as_str(), model(b)?, *pose)))
        .collect::<Result<Vec<_>, TrackError>>()?;
    let fixed: Vec<(&BoneModel, Pose)> = placed.iter().map(|&(_, m, p)| (m, p)).collect();
    send(WorkerEvent::Track(TrackEvent::Started {
        total: job.bones.len(),
    }));
    let images = load_search_frame(
        &inputs.study,
        &inputs.models,
        inputs.renderer.as_ref(),
        &inputs.settings,
        preprocess,
        job.frame,
    )?;
    let search = FrameSearch {
        cameras: inputs.study.views.iter().map(|v| &v.camera).collect(),
        images: &images,
        renderer: inputs.renderer.as_ref(),
        settings: &inputs.settings,
        options: &job.options,
        clicks: &job.clicks,
        cancel: Some(cancel),
    };
    let finished = search.bones(
        &order,
        &fixed,
        &mut |bone, stage, fraction| {
            send(WorkerEvent::Searching {
                bone: bone.to_string(),
                stage: stage.to_string(),
                fraction,
            })
        },
        &mut |bone, model, found| {
            let best = found.candidates[0].pose;
            let warnings = placed
                .iter()
                .flat_map(|(name, other, pose)| {
                    end_to_end_pairs(&[(name, other, *pose), (bone, model, best)])
                })
                .map(|pair| pair.warning())
                .collect();
            if let Some((name, model)) = inputs.models.get_key_value(bone) {
                placed.push((name, model, best));
            }
            send(WorkerEvent::Found {
                bone: bone.to_string(),
                frame: job.frame,
                found: found.clone(),
                warnings,
            })
        },
    )?;
    send(WorkerEvent::Track(TrackEvent::Finished {
        cancelled: !finished,
        error: None,
    }));
    Ok(())
}
