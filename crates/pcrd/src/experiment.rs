//! The poses file of an experiment (`--input experiment:FILE --poses-out FILE.csv`): at
//! the end of each measured dwell of the playlist, the commanded end-effector pose (the
//! model's prediction: the inverse model placed the legs there) beside the tracker's base
//! and tip marker poses averaged over the dwell's measurement window, as
//! `pcr calibrate tip-marker` and `pcr experiment report` read it
//! ([`pcr_analysis::poses_file`]).
//!
//! Only fresh poses count, each tracker sample once (by its device timestamp: the tick
//! reads the newest pose at 25 Hz, the tracker sends at its own rate). A dwell during
//! which the tracker saw no fresh base and tip pose writes no row and says so: a pose
//! is never made up.
//!
//! The rows are written and flushed on the file's own thread: the tick hands each over
//! without waiting (a slow disk never delays a setpoint).

use std::fs::File;
use std::path::Path;
use std::sync::mpsc::{sync_channel, SyncSender, TrySendError};
use std::thread::JoinHandle;

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3, Vector4};
use pcr_analysis::poses_file::PoseRow;
use pcr_analysis::tip_marker::MarkerSample;
use pcr_igtl::client::StreamState;
use pcr_igtl::header::Timestamp;
use pcr_teleop::input::playlist::{Visit, VisitEvent};

use crate::daemon::{TickObserver, TickReport};

/// Writes the poses file of an experiment, one row per measured dwell.
#[derive(Debug)]
pub struct PosesWriter {
    /// Each visit's label and commanded pose, in playing order.
    visits: Vec<(String, Isometry3<f64>)>,
    rows: RowWriter,
    window: Window,
    tally: Tally,
    failure: Option<String>,
}

/// Rows the tick may hand over before the file's thread has written them: one comes per
/// measured dwell (seconds apart), so a full queue means the disk has stopped.
const ROW_QUEUE: usize = 64;

/// The poses file's thread and the queue to it.
#[derive(Debug)]
struct RowWriter {
    rows: Option<SyncSender<PoseRow>>,
    thread: Option<JoinHandle<Option<String>>>,
}

impl RowWriter {
    /// Starts the thread that serialises and flushes each row into `file`; it returns the
    /// first write failure when the queue closes (and writes nothing after one).
    fn start(file: File) -> std::io::Result<Self> {
        let (rows, queue) = sync_channel::<PoseRow>(ROW_QUEUE);
        let thread = std::thread::Builder::new()
            .name("pcrd-poses".into())
            .spawn(move || {
                let mut out = csv::Writer::from_writer(file);
                let mut failure = None;
                for row in queue {
                    if failure.is_some() {
                        continue;
                    }
                    let written = out
                        .serialize(&row)
                        .and_then(|()| out.flush().map_err(csv::Error::from));
                    if let Err(e) = written {
                        tracing::error!(error = %e, "cannot write the poses file");
                        failure = Some(e.to_string());
                    }
                }
                failure
            })?;
        Ok(Self {
            rows: Some(rows),
            thread: Some(thread),
        })
    }

    /// Hands `row` to the thread without waiting; why not, when it cannot take it.
    fn send(&self, row: PoseRow) -> Result<(), String> {
        let Some(rows) = &self.rows else {
            return Err("the poses file is closed".into());
        };
        rows.try_send(row).map_err(|e| match e {
            TrySendError::Full(_) => {
                "the poses file's writer fell behind: a row was dropped".into()
            }
            TrySendError::Disconnected(_) => "the poses file's writer stopped".into(),
        })
    }

    /// Closes the queue, waits for the rows in it to be written; the first failure.
    fn finish(&mut self) -> Option<String> {
        self.rows = None;
        match self.thread.take().map(JoinHandle::join) {
            Some(Ok(failure)) => failure,
            Some(Err(_)) => Some("the poses file's writer panicked".into()),
            None => None,
        }
    }
}

/// What became of the visits so far.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Tally {
    /// Rows handed to the file (written unless the file reports a failure).
    pub measured: usize,
    /// Measured dwells the tracker did not see (no row).
    pub untracked: usize,
    /// Visits given up (the gate refused the way there).
    pub unreachable: usize,
}

/// The tracker samples of the measurement window in progress.
#[derive(Debug, Clone, Default)]
struct Window {
    base: PoseMean,
    tip: PoseMean,
    last: Option<(Timestamp, Timestamp)>,
}

/// A running mean of poses: positions averaged, rotations by the normalised sum of
/// sign-aligned quaternions (the chordal mean, exact enough for a tracker's spread of
/// a fraction of a degree).
#[derive(Debug, Clone, Default)]
struct PoseMean {
    position: Vector3<f64>,
    rotation: Vector4<f64>,
    count: usize,
}

impl PoseMean {
    fn add(&mut self, pose: &Isometry3<f64>) {
        let q = pose.rotation.coords;
        let aligned = if self.count > 0 && q.dot(&self.rotation) < 0.0 {
            -q
        } else {
            q
        };
        self.position += pose.translation.vector;
        self.rotation += aligned;
        self.count += 1;
    }

    fn mean(&self) -> Option<Isometry3<f64>> {
        if self.count == 0 {
            return None;
        }
        let rotation = UnitQuaternion::try_new(Quaternion::from(self.rotation), 1e-9)?;
        Some(Isometry3::from_parts(
            Translation3::from(self.position / self.count as f64),
            rotation,
        ))
    }
}

impl PosesWriter {
    /// Creates the poses file at `path`, which must not exist (measurements are never
    /// overwritten), and starts its thread: before the session starts, so a path that
    /// cannot be written stops it before the board is touched.
    pub fn create(path: &Path) -> std::io::Result<Self> {
        let rows = RowWriter::start(File::create_new(path)?)?;
        Ok(Self {
            visits: Vec::new(),
            rows,
            window: Window::default(),
            tally: Tally::default(),
            failure: None,
        })
    }

    /// The visits whose measurements become rows (the player's, in playing order).
    pub fn set_visits(&mut self, visits: &[Visit]) {
        self.visits = visits.iter().map(|v| (v.label.clone(), v.target)).collect();
    }

    /// Waits for every row to be written; what became of the visits, and the first
    /// failure if the file could not be written in full.
    pub fn finish(mut self) -> (Tally, Option<String>) {
        let written = self.rows.finish();
        (self.tally, self.failure.or(written))
    }

    fn sample(&mut self, report: &TickReport) {
        let Some(tracker) = &report.tracker else {
            return;
        };
        let (
            StreamState::Fresh {
                pose: base,
                device_time: base_time,
                ..
            },
            StreamState::Fresh {
                pose: tip,
                device_time: tip_time,
                ..
            },
        ) = (&tracker.base.state, &tracker.tip.state)
        else {
            return;
        };
        let times = (*base_time, *tip_time);
        if self.window.last == Some(times) {
            return;
        }
        self.window.last = Some(times);
        self.window.base.add(base);
        self.window.tip.add(tip);
    }

    fn finish_visit(&mut self, visit: usize) {
        let window = std::mem::take(&mut self.window);
        let Some((label, predicted)) = self.visits.get(visit).cloned() else {
            return;
        };
        let (Some(base_marker), Some(tip_marker)) = (window.base.mean(), window.tip.mean()) else {
            self.tally.untracked += 1;
            tracing::warn!(
                visit,
                %label,
                "the tracker saw no fresh base and tip pose while measuring: no row"
            );
            return;
        };
        let row = PoseRow::new(
            Some(label.clone()),
            &MarkerSample {
                predicted,
                base_marker,
                tip_marker,
            },
        );
        match self.rows.send(row) {
            Ok(()) => {
                self.tally.measured += 1;
                tracing::info!(visit, %label, samples = window.tip.count, "pose measured");
            }
            Err(e) if self.failure.is_none() => {
                tracing::error!(error = %e, "cannot write the poses file");
                self.failure = Some(e);
            }
            Err(_) => {}
        }
    }
}

impl TickObserver for PosesWriter {
    fn observe(&mut self, report: &TickReport) {
        let Some(tick) = report.experiment else {
            return;
        };
        if tick.measuring {
            self.sample(report);
        }
        match tick.event {
            Some((visit, VisitEvent::Measured)) => self.finish_visit(visit),
            Some((visit, VisitEvent::Unreachable)) => {
                self.tally.unreachable += 1;
                let label = self.visits.get(visit).map_or("", |v| v.0.as_str());
                tracing::warn!(visit, %label, "pose not reached (the gate refused the way there): skipped");
                self.window = Window::default();
            }
            Some((_, VisitEvent::Interrupted)) => self.window = Window::default(),
            _ => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_mean_of_poses_is_their_middle_whatever_the_quaternion_signs() {
        let mut mean = PoseMean::default();
        let a = Isometry3::from_parts(
            Translation3::new(0.0, 0.0, 0.01),
            UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.0, 0.01)),
        );
        let b = Isometry3::from_parts(
            Translation3::new(0.002, 0.0, 0.01),
            UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.0, 0.03)),
        );
        mean.add(&a);
        // The same rotation as b with the opposite quaternion sign.
        let flipped = UnitQuaternion::new_unchecked(-b.rotation.into_inner());
        mean.add(&Isometry3::from_parts(b.translation, flipped));
        let m = mean.mean().unwrap();
        assert!((m.translation.vector - Vector3::new(0.001, 0.0, 0.01)).norm() < 1e-15);
        assert!((m.rotation.scaled_axis() - Vector3::new(0.0, 0.0, 0.02)).norm() < 1e-9);
        assert_eq!(PoseMean::default().mean(), None);
    }
}
