//! Background jobs (reading a file, generating the sample, saving a snapshot): each runs off
//! the interface thread where there are threads, reports its progress, and can be cancelled.
//! Renders and preparations have their own worker ([`crate::render::RenderService`]); the
//! interface shows both kinds of wait the same way (`ui.rs`, the progress overlay).
//!
//! A job that can stop half-way (the normals, [`ptm_core::NormalMap::compute_with`]) reads
//! [`JobProgress::is_cancelled`] and stops. The readers and the sample cannot be interrupted,
//! so cancelling them detaches: the job runs to its end on its thread and its result is
//! dropped; either way the interface is free at once and the map on show stays.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, mpsc};

use web_time::Instant;

use crate::platform;

/// What a job has done, written by the job and read by the interface.
#[derive(Debug, Default)]
pub struct JobProgress {
    done: AtomicU64,
    total: AtomicU64,
    cancelled: AtomicBool,
}

impl JobProgress {
    /// Reports `done` of `total` units.
    pub fn report(&self, done: u64, total: u64) {
        self.done.store(done, Ordering::Relaxed);
        self.total.store(total, Ordering::Relaxed);
    }

    /// The fraction done, if the job said how much there is.
    pub fn fraction(&self) -> Option<f32> {
        let total = self.total.load(Ordering::Relaxed);
        (total > 0).then(|| (self.done.load(Ordering::Relaxed) as f32 / total as f32).clamp(0.0, 1.0))
    }

    /// Whether the user cancelled the job.
    pub fn is_cancelled(&self) -> bool {
        self.cancelled.load(Ordering::Relaxed)
    }
}

/// What a running job is handed: where to report progress and whether it was cancelled.
pub struct JobContext<'a> {
    report: &'a (dyn Fn(u64, u64) + Sync),
    progress: &'a JobProgress,
}

impl JobContext<'_> {
    /// Reports `done` of `total` units (and asks the interface to repaint).
    pub fn report(&self, done: u64, total: u64) {
        (self.report)(done, total);
    }

    /// The cancel flag, for work that checks it as it goes.
    pub fn cancel_flag(&self) -> &AtomicBool {
        &self.progress.cancelled
    }
}

/// One job: what it is doing, its progress, and where its result arrives.
pub struct Job<T> {
    label: String,
    progress: Arc<JobProgress>,
    result: mpsc::Receiver<T>,
    started: Instant,
}

/// What polling a job found.
pub enum JobPoll<T> {
    /// Still running.
    Running,
    /// Finished with this result.
    Done(T),
    /// The job ended without a result (it panicked); the message says which job.
    Lost(String),
}

impl<T: Send + 'static> Job<T> {
    /// Starts `work` in the background; `ctx` is asked to repaint on progress and at the end.
    pub fn spawn(
        label: impl Into<String>,
        ctx: &egui::Context,
        work: impl FnOnce(&JobContext<'_>) -> T + Send + 'static,
    ) -> Self {
        let progress = Arc::new(JobProgress::default());
        let (send, result) = mpsc::channel();
        let (p, ctx) = (progress.clone(), ctx.clone());
        platform::run_in_background(move || {
            let report = |done: u64, total: u64| {
                p.report(done, total);
                ctx.request_repaint();
            };
            let out = work(&JobContext { report: &report, progress: &p });
            if !p.is_cancelled() {
                let _ = send.send(out);
            }
            ctx.request_repaint();
        });
        Self { label: label.into(), progress, result, started: Instant::now() }
    }

    /// What the job is doing ("Reading coin.ptm").
    pub fn label(&self) -> &str {
        &self.label
    }

    /// Its progress.
    pub fn progress(&self) -> &JobProgress {
        &self.progress
    }

    /// Seconds since it started.
    pub fn elapsed(&self) -> f32 {
        self.started.elapsed().as_secs_f32()
    }

    /// Cancels it: its result will be dropped.
    pub fn cancel(&self) {
        self.progress.cancelled.store(true, Ordering::Relaxed);
    }

    /// Takes the result if there is one.
    pub fn poll(&self) -> JobPoll<T> {
        match self.result.try_recv() {
            Ok(out) => JobPoll::Done(out),
            Err(mpsc::TryRecvError::Empty) => JobPoll::Running,
            Err(mpsc::TryRecvError::Disconnected) => {
                JobPoll::Lost(format!("{}: the job stopped unexpectedly", self.label))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wait<T: Send + 'static>(job: &Job<T>) -> JobPoll<T> {
        let deadline = Instant::now() + std::time::Duration::from_secs(10);
        loop {
            match job.poll() {
                JobPoll::Running if Instant::now() < deadline => {
                    std::thread::sleep(std::time::Duration::from_millis(5))
                }
                other => return other,
            }
        }
    }

    #[test]
    fn a_job_reports_progress_and_its_result() {
        let ctx = egui::Context::default();
        let (go, gate) = mpsc::channel::<()>();
        let job = Job::spawn("counting", &ctx, move |job| {
            job.report(1, 4);
            let _ = gate.recv();
            42
        });
        while job.progress().fraction().is_none() {
            std::thread::yield_now();
        }
        assert_eq!(job.progress().fraction(), Some(0.25));
        go.send(()).unwrap();
        assert!(matches!(wait(&job), JobPoll::Done(42)));
    }

    #[test]
    fn a_cancelled_job_delivers_nothing() {
        let ctx = egui::Context::default();
        let (go, gate) = mpsc::channel::<()>();
        let (seen, saw) = mpsc::channel::<bool>();
        let job = Job::spawn("slow", &ctx, move |job| {
            let _ = gate.recv();
            let _ = seen.send(job.cancel_flag().load(Ordering::Relaxed));
            1
        });
        job.cancel();
        go.send(()).unwrap();
        assert!(matches!(wait(&job), JobPoll::Lost(_)));
        assert_eq!(saw.recv().ok(), Some(true), "the work sees the cancel");
    }
}
