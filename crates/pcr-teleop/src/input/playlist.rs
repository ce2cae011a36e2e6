//! Experiment playlists: a list of poses the robot visits one after the other, dwelling
//! at each so that an optical tracker can measure it (the seed's calibration,
//! repeatability and accuracy experiments, Sec. 3.8.4).
//!
//! A playlist is not a way around the operator: its moves are [`Motion::Toward`]
//! commands that the core turns into steps at the jog speed, each through the gate, and
//! it moves only while its enabling input is held ([`Hold::Held`]: the deadman of a
//! gamepad, a SpaceMouse button, a pose stream's clutch) or, on a bench with nobody at
//! the robot, in a bench mode the session's config must switch on and whose speed it
//! caps. A release pauses the visit (a dwell starts again from its beginning), a fault
//! pauses it until the operator clears it and presses again, and in bench mode a fault
//! ends the playlist: nobody is there to clear it.
//!
//! Example (TOML): the neutral pose, then two poses visited three times each,
//! independently (round by round: neutral, x, tilt, x, tilt, x, tilt):
//!
//! ```toml
//! dwell_s = 2.0     # held still at each pose, the measurement at its end
//! measure_s = 0.5   # the tracker is averaged over the dwell's last 0.5 s
//! [[pose]]
//! label = "neutral"
//! [[pose]]
//! label = "x+4"
//! offset_mm = [4.0, 0.0, 0.0]
//! repeats = 3
//! [[pose]]
//! label = "tilt-x"
//! rotation_deg = [10.0, 0.0, 0.0]
//! repeats = 3
//! ```
//!
//! Poses are written relative to home: `offset_mm` is the position change in the home
//! frame, `rotation_deg` a rotation vector in the home frame (the pose is
//! `home * (offset, rotation)`); or by the legs' actuations, `legs_mm`, which the daemon
//! turns into the pose the model finds for them before it plays the list.

use std::time::Duration;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde::Deserialize;

use super::{JawCommand, Motion, OperatorCommand};
use crate::ik::LEGS;
use crate::settings_error::{check_range, SettingsError};
use crate::teleop::TeleopState;

/// Longest label, characters (labels are CSV cells and log fields).
pub const MAX_LABEL_CHARS: usize = 64;

/// Most repeats of one pose.
pub const MAX_REPEATS: u32 = 100;

/// Most visits a playlist may expand to (poses times their repeats).
pub const MAX_VISITS: usize = 10_000;

/// How close the accepted target must come to a pose to count as there, m (the
/// interpolation's rounding is far below it; the pots resolve about 20 um).
pub const ARRIVED_M: f64 = 1e-6;

/// How close the accepted target's rotation must come to a pose's, rad.
pub const ARRIVED_RAD: f64 = 1e-5;

/// How much closer the target must get to count as progress, m (rotation: this over
/// [`PROGRESS_LENGTH_M`]).
const PROGRESS_M: f64 = 1e-6;

/// The length that turns a rotation into a distance for the progress check, m: the
/// seed's characteristic length of the gripper (Sec. 3.8.4, 8.25 mm).
const PROGRESS_LENGTH_M: f64 = 8.25e-3;

/// One pose of a playlist file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlaylistPose {
    /// A name for the reports (at most [`MAX_LABEL_CHARS`] characters, no comma,
    /// quote or line break).
    pub label: String,
    /// Position change from home in the home frame, mm. Default 0.
    #[serde(default)]
    pub offset_mm: [f64; 3],
    /// Rotation from home as a rotation vector in the home frame, deg. Default 0.
    #[serde(default)]
    pub rotation_deg: [f64; 3],
    /// Instead of `offset_mm` and `rotation_deg`: each leg's actuation from home, mm; the
    /// pose is where the model puts the end effector for these legs
    /// ([`Playlist::resolve_legs`], before playing).
    #[serde(default)]
    pub legs_mm: Option<[f64; LEGS]>,
    /// How long the robot stays still at this pose, s; the file's `dwell_s` when
    /// absent.
    #[serde(default)]
    pub dwell_s: Option<f64>,
    /// Whether the tracker is measured at the end of the dwell (false for a pose the
    /// robot only passes through, such as the excursion of a repeatability test).
    /// Default true.
    #[serde(default = "default_true")]
    pub measure: bool,
    /// How many times the pose is visited, each in its own round through the list (so
    /// each visit is actuated independently). Default 1.
    #[serde(default = "default_repeats")]
    pub repeats: u32,
}

fn default_true() -> bool {
    true
}
fn default_repeats() -> u32 {
    1
}
fn default_dwell_s() -> f64 {
    2.0
}
fn default_measure_s() -> f64 {
    0.5
}
fn default_unreachable_after_s() -> f64 {
    5.0
}

/// A playlist file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Playlist {
    /// Default dwell at each pose, s. Default 2.
    #[serde(default = "default_dwell_s")]
    pub dwell_s: f64,
    /// The tracker is averaged over the dwell's last `measure_s`, s (at most any
    /// dwell). Default 0.5.
    #[serde(default = "default_measure_s")]
    pub measure_s: f64,
    /// A visit whose target has come no closer for this long while the robot is
    /// engaged is given up as unreachable (the gate refused the way there) and the
    /// playlist goes on with the next, s. Default 5.
    #[serde(default = "default_unreachable_after_s")]
    pub unreachable_after_s: f64,
    /// The poses, in order.
    #[serde(rename = "pose")]
    pub poses: Vec<PlaylistPose>,
}

impl Playlist {
    /// Checks every number is finite and in range, labels are usable, and the list is
    /// neither empty nor too long. Keys are named as `pose.KEY`, with the failing
    /// pose's index in [`Self::failing_pose`].
    pub fn validate(&self) -> Result<(), SettingsError> {
        check_range("dwell_s", self.dwell_s, 0.0, 600.0, "0 to 600 s")?;
        check_range("measure_s", self.measure_s, 0.04, 60.0, "0.04 to 60 s")?;
        check_range(
            "unreachable_after_s",
            self.unreachable_after_s,
            0.5,
            600.0,
            "0.5 to 600 s",
        )?;
        if self.poses.is_empty() {
            return Err(SettingsError::new(
                "pose",
                "a playlist needs at least one [[pose]]".into(),
            ));
        }
        self.poses.iter().try_for_each(|p| self.validate_pose(p))?;
        let visits: u64 = self.poses.iter().map(|p| u64::from(p.repeats)).sum();
        if visits > MAX_VISITS as u64 {
            return Err(SettingsError::new(
                "pose.repeats",
                format!("{visits} visits in all; at most {MAX_VISITS}"),
            ));
        }
        Ok(())
    }

    /// The index of the first pose that makes [`Self::validate`] fail, if a pose does.
    pub fn failing_pose(&self) -> Option<usize> {
        self.poses
            .iter()
            .position(|p| self.validate_pose(p).is_err())
    }

    fn validate_pose(&self, pose: &PlaylistPose) -> Result<(), SettingsError> {
        let label_ok = !pose.label.trim().is_empty()
            && pose.label.chars().count() <= MAX_LABEL_CHARS
            && !pose
                .label
                .chars()
                .any(|c| c.is_control() || c == ',' || c == '"');
        if !label_ok {
            return Err(SettingsError::new("pose.label", format!(
                    "{:?}: a label is 1 to {MAX_LABEL_CHARS} characters without commas, quotes or control characters",
                    pose.label
                )));
        }
        for v in pose.offset_mm {
            check_range("pose.offset_mm", v, -100.0, 100.0, "within +-100 mm")?;
        }
        if let Some(legs) = pose.legs_mm {
            for v in legs {
                check_range("pose.legs_mm", v, -100.0, 100.0, "within +-100 mm")?;
            }
            if pose.offset_mm != [0.0; 3] || pose.rotation_deg != [0.0; 3] {
                return Err(SettingsError::new(
                    "pose.legs_mm",
                    "a pose is given by legs_mm or by offset_mm and rotation_deg, not both".into(),
                ));
            }
        }
        let angle_deg = Vector3::from(pose.rotation_deg).norm();
        check_range(
            "pose.rotation_deg",
            angle_deg,
            0.0,
            180.0,
            "a rotation vector of at most 180 deg",
        )?;
        let dwell_s = pose.dwell_s.unwrap_or(self.dwell_s);
        check_range("pose.dwell_s", dwell_s, 0.0, 600.0, "0 to 600 s")?;
        if pose.measure && dwell_s < self.measure_s {
            return Err(SettingsError::new(
                "pose.dwell_s",
                format!(
                    "{dwell_s} s is shorter than the measurement at its end (measure_s = {} s)",
                    self.measure_s
                ),
            ));
        }
        check_range(
            "pose.repeats",
            f64::from(pose.repeats),
            1.0,
            f64::from(MAX_REPEATS),
            "1 to 100",
        )
    }

    /// Turns every pose given by its legs into the pose `pose_of` finds for them (the
    /// model's forward solve), written relative to `home` like the others. On the first
    /// pose it cannot place, its index and why.
    pub fn resolve_legs(
        &mut self,
        home: &Isometry3<f64>,
        mut pose_of: impl FnMut(&[f64; LEGS]) -> Result<Isometry3<f64>, String>,
    ) -> Result<(), (usize, String)> {
        for (index, pose) in self.poses.iter_mut().enumerate() {
            let Some(legs_mm) = pose.legs_mm else {
                continue;
            };
            let legs_m = legs_mm.map(|v| v * 1e-3);
            let placed = pose_of(&legs_m).map_err(|why| (index, why))?;
            let relative = home.inverse() * placed;
            pose.offset_mm = (relative.translation.vector * 1e3).into();
            pose.rotation_deg = relative.rotation.scaled_axis().map(f64::to_degrees).into();
            pose.legs_mm = None;
        }
        Ok(())
    }

    /// The visits in playing order: round `r` visits, in file order, every pose with
    /// more than `r` repeats (poses given by their legs resolved first).
    pub fn visits(&self, home: &Isometry3<f64>) -> Vec<Visit> {
        let rounds = self.poses.iter().map(|p| p.repeats).max().unwrap_or(0);
        (0..rounds)
            .flat_map(|round| {
                self.poses
                    .iter()
                    .enumerate()
                    .filter(move |(_, p)| p.repeats > round)
                    .map(move |(pose, p)| Visit {
                        pose,
                        round,
                        label: p.label.clone(),
                        target: home * relative_pose(p.offset_mm, p.rotation_deg),
                        dwell: seconds(p.dwell_s.unwrap_or(self.dwell_s)),
                        measure: p.measure,
                    })
            })
            .collect()
    }
}

/// The pose `offset_mm` away and turned by the rotation vector `rotation_deg`.
fn relative_pose(offset_mm: [f64; 3], rotation_deg: [f64; 3]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(Vector3::from(offset_mm) * 1e-3),
        UnitQuaternion::from_scaled_axis(Vector3::from(rotation_deg).map(f64::to_radians)),
    )
}

/// `s` seconds; none for a value [`Playlist::validate`] refuses (negative, NaN, huge),
/// so that an unchecked file cannot panic here.
fn seconds(s: f64) -> Duration {
    Duration::try_from_secs_f64(s).unwrap_or(Duration::ZERO)
}

/// One visit of a pose.
#[derive(Debug, Clone, PartialEq)]
pub struct Visit {
    /// The pose's index in the file.
    pub pose: usize,
    /// The round (0 for a pose's first visit).
    pub round: u32,
    /// The pose's label.
    pub label: String,
    /// The end-effector pose in the robot's base frame.
    pub target: Isometry3<f64>,
    /// How long the robot stays still there.
    pub dwell: Duration,
    /// Whether the tracker is measured at the dwell's end.
    pub measure: bool,
}

/// What enables the playlist's motion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Hold {
    /// An operator's input: the playlist moves only while it is enabled.
    Held,
    /// The config's bench mode: no hold, at most these speeds (m/s, rad/s).
    Bench {
        /// Translation speed cap, m/s.
        linear_m_s: f64,
        /// Rotation speed cap, rad/s.
        angular_rad_s: f64,
    },
}

/// The core's state after the last tick, as the playlist needs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoreFeedback {
    /// The core's state.
    pub state: TeleopState,
    /// The accepted end-effector target.
    pub target: Isometry3<f64>,
}

/// Where the playlist is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// Going to the visit's pose (or paused on the way: released, faulted, braked).
    Moving,
    /// Standing at the pose since the dwell started; the measurement window is the
    /// dwell's last `measure_s`.
    Dwelling {
        /// When the dwell started.
        since: Duration,
    },
    /// Every visit is done.
    Finished,
    /// A fault in bench mode ended it.
    Aborted,
}

/// What happened to a visit this tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VisitEvent {
    /// The pose was reached and the dwell started.
    Arrived,
    /// The dwell ended with the robot still at the pose: the measurement window (the
    /// dwell's last `measure_s`, up to this tick) is complete.
    Measured,
    /// The dwell ended at a pose that is not measured.
    Passed,
    /// The dwell was cut short (released, a fault, the target moved): it starts again.
    Interrupted,
    /// The target came no closer for `unreachable_after_s`: given up.
    Unreachable,
}

/// The playlist's state this tick, for the recorder and the poses file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PlaylistTick {
    /// The visit in progress (or the last one once finished).
    pub visit: usize,
    /// Where it is.
    pub phase: Phase,
    /// Inside the measurement window of a measured visit.
    pub measuring: bool,
    /// What happened to the visit `event.0` this tick.
    pub event: Option<(usize, VisitEvent)>,
}

/// Plays a playlist: one [`OperatorCommand`] per tick from the hold and the core's
/// feedback of the last tick. Sans-IO: the caller gives the time.
#[derive(Debug, Clone)]
pub struct PlaylistPlayer {
    visits: Vec<Visit>,
    measure: Duration,
    unreachable_after: Duration,
    hold: Hold,
    jog: (f64, f64),
    next: usize,
    phase: Phase,
    progress: Progress,
    last: PlaylistTick,
    press: Press,
}

/// The deadman rule for the hold, kept by the player itself: the playlist moves only on a
/// press seen after a release while the core is up (idle or engaged), so a hold held
/// since before the board came up, or through a fault, needs a release and a fresh
/// press. (The daemon gives the core a released command until the board is up, which the
/// core alone could take for the operator's release.)
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
struct Press {
    released_while_up: bool,
    pressed: bool,
}

impl Press {
    /// This tick's hold state; whether the playlist may move.
    fn update(&mut self, held: bool, state: TeleopState) -> bool {
        let up = matches!(state, TeleopState::Idle | TeleopState::Engaged);
        if !up {
            *self = Self::default();
            return false;
        }
        if !held {
            self.released_while_up = true;
        }
        self.pressed = held && (self.pressed || self.released_while_up);
        self.pressed
    }
}

/// The closest the target came to the visit's pose, and when it last came closer.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Progress {
    best_m: f64,
    at: Duration,
}

impl PlaylistPlayer {
    /// A player of `playlist` from `home`, enabled by `hold`, moving at the jog speed
    /// (`jog_m_s`, `jog_rad_s`; a bench mode's caps lower it); the playlist's
    /// [`Playlist::validate`] error when it is not one.
    pub fn new(
        playlist: &Playlist,
        home: &Isometry3<f64>,
        hold: Hold,
        jog: (f64, f64),
    ) -> Result<Self, SettingsError> {
        playlist.validate()?;
        let visits = playlist.visits(home);
        let phase = if visits.is_empty() {
            Phase::Finished
        } else {
            Phase::Moving
        };
        Ok(Self {
            visits,
            measure: seconds(playlist.measure_s),
            unreachable_after: seconds(playlist.unreachable_after_s),
            hold,
            jog,
            next: 0,
            phase,
            progress: Progress {
                best_m: f64::INFINITY,
                at: Duration::ZERO,
            },
            last: PlaylistTick {
                visit: 0,
                phase,
                measuring: false,
                event: None,
            },
            press: Press::default(),
        })
    }

    /// The visits in playing order.
    pub fn visits(&self) -> &[Visit] {
        &self.visits
    }

    /// The state after the last [`Self::command`].
    pub fn tick(&self) -> PlaylistTick {
        self.last
    }

    /// True once every visit is done or a bench-mode fault ended the playlist.
    pub fn is_finished(&self) -> bool {
        matches!(self.phase, Phase::Finished | Phase::Aborted)
    }

    /// True when a bench-mode fault ended the playlist.
    pub fn is_aborted(&self) -> bool {
        self.phase == Phase::Aborted
    }

    /// This tick's command. `held` is the enabling input's command (ignored in bench
    /// mode but for its fault-clear request); `core` is the core after the last tick.
    pub fn command(
        &mut self,
        now: Duration,
        held: &OperatorCommand,
        core: &CoreFeedback,
    ) -> OperatorCommand {
        let mut event = None;
        let enabled = self.enabled(held, core);
        if !self.is_finished() {
            event = self.advance(now, enabled, core);
        }
        let measuring = self.in_window(now);
        self.last = PlaylistTick {
            visit: self.next.min(self.visits.len().saturating_sub(1)),
            phase: self.phase,
            measuring,
            event,
        };
        let mut command = OperatorCommand::stop();
        command.clear_fault = held.clear_fault && !held.enabled;
        command.zero_forces = held.zero_forces && !held.enabled;
        if let (true, false, Some(visit)) =
            (enabled, self.is_finished(), self.visits.get(self.next))
        {
            let (linear_m_s, angular_rad_s) = self.speeds();
            command.enabled = true;
            command.motion = Motion::Toward {
                pose: visit.target,
                linear_m_s,
                angular_rad_s,
            };
            command.jaws = [JawCommand::Hold; 2];
        }
        command
    }

    /// Whether the playlist may move this tick: the hold is pressed (see
    /// [`Press`]), or in bench mode the core is up and not faulted (a fault in bench mode
    /// ends the playlist).
    fn enabled(&mut self, held: &OperatorCommand, core: &CoreFeedback) -> bool {
        match self.hold {
            Hold::Held => self.press.update(held.enabled, core.state),
            Hold::Bench { .. } => {
                if matches!(core.state, TeleopState::Fault(_)) && !self.is_finished() {
                    self.phase = Phase::Aborted;
                }
                matches!(core.state, TeleopState::Idle | TeleopState::Engaged)
            }
        }
    }

    /// The speeds of the moves: the jog speed, capped in bench mode.
    fn speeds(&self) -> (f64, f64) {
        let (jog_m_s, jog_rad_s) = self.jog;
        match self.hold {
            Hold::Held => (jog_m_s, jog_rad_s),
            Hold::Bench {
                linear_m_s,
                angular_rad_s,
            } => (jog_m_s.min(linear_m_s), jog_rad_s.min(angular_rad_s)),
        }
    }

    /// Moves the state machine on by one tick; what happened to the current visit.
    fn advance(
        &mut self,
        now: Duration,
        enabled: bool,
        core: &CoreFeedback,
    ) -> Option<(usize, VisitEvent)> {
        let index = self.next;
        let visit = self.visits.get(index)?;
        let engaged = enabled && core.state == TeleopState::Engaged;
        let distance_m = distance(&core.target, &visit.target);
        let there = at(&core.target, &visit.target);
        match self.phase {
            Phase::Dwelling { .. } if !(engaged && there) => {
                self.phase = Phase::Moving;
                self.progress = Progress {
                    best_m: distance_m,
                    at: now,
                };
                Some((index, VisitEvent::Interrupted))
            }
            Phase::Dwelling { since } if now.saturating_sub(since) >= visit.dwell => {
                let event = match visit.measure {
                    true => VisitEvent::Measured,
                    false => VisitEvent::Passed,
                };
                self.next_visit(now);
                Some((index, event))
            }
            Phase::Dwelling { .. } | Phase::Finished | Phase::Aborted => None,
            Phase::Moving if engaged && there => {
                self.phase = Phase::Dwelling { since: now };
                Some((index, VisitEvent::Arrived))
            }
            Phase::Moving => self.check_progress(now, engaged, distance_m),
        }
    }

    /// Counts progress towards the visit's pose while engaged; a visit that made none
    /// for `unreachable_after` is given up.
    fn check_progress(
        &mut self,
        now: Duration,
        engaged: bool,
        distance_m: f64,
    ) -> Option<(usize, VisitEvent)> {
        if !engaged || distance_m < self.progress.best_m - PROGRESS_M {
            self.progress = Progress {
                best_m: distance_m.min(self.progress.best_m),
                at: now,
            };
            return None;
        }
        if now.saturating_sub(self.progress.at) < self.unreachable_after {
            return None;
        }
        let index = self.next;
        self.next_visit(now);
        Some((index, VisitEvent::Unreachable))
    }

    fn next_visit(&mut self, now: Duration) {
        self.next += 1;
        self.phase = if self.next < self.visits.len() {
            Phase::Moving
        } else {
            Phase::Finished
        };
        self.progress = Progress {
            best_m: f64::INFINITY,
            at: now,
        };
    }

    /// Inside the current visit's measurement window at `now`.
    fn in_window(&self, now: Duration) -> bool {
        match (self.phase, self.visits.get(self.next)) {
            (Phase::Dwelling { since }, Some(visit)) if visit.measure => {
                now.saturating_sub(since) + self.measure >= visit.dwell
            }
            _ => false,
        }
    }
}

/// True when `target` is at `pose` (within [`ARRIVED_M`] and [`ARRIVED_RAD`]).
fn at(target: &Isometry3<f64>, pose: &Isometry3<f64>) -> bool {
    (target.translation.vector - pose.translation.vector).norm() <= ARRIVED_M
        && target.rotation.angle_to(&pose.rotation) <= ARRIVED_RAD
}

/// Position distance plus rotation times [`PROGRESS_LENGTH_M`], m.
fn distance(target: &Isometry3<f64>, pose: &Isometry3<f64>) -> f64 {
    (target.translation.vector - pose.translation.vector).norm()
        + PROGRESS_LENGTH_M * target.rotation.angle_to(&pose.rotation)
}

#[cfg(test)]
mod tests {
    use super::*;

    const TICK: Duration = Duration::from_millis(40);

    fn playlist() -> Playlist {
        toml::from_str(
            r#"
            dwell_s = 0.4
            measure_s = 0.2
            unreachable_after_s = 1.0
            [[pose]]
            label = "neutral"
            [[pose]]
            label = "x+1"
            offset_mm = [1.0, 0.0, 0.0]
            repeats = 2
            [[pose]]
            label = "pass"
            rotation_deg = [0.0, 0.0, 2.0]
            measure = false
            "#,
        )
        .unwrap()
    }

    fn held(enabled: bool) -> OperatorCommand {
        OperatorCommand {
            enabled,
            ..OperatorCommand::stop()
        }
    }

    /// A core that follows every Toward command at once (the gate passes all).
    struct FakeCore {
        feedback: CoreFeedback,
        refuse_beyond_m: f64,
    }

    impl FakeCore {
        fn new() -> Self {
            Self {
                feedback: CoreFeedback {
                    state: TeleopState::Idle,
                    target: Isometry3::identity(),
                },
                refuse_beyond_m: f64::INFINITY,
            }
        }

        fn apply(&mut self, command: &OperatorCommand) {
            self.feedback.state = match (command.enabled, self.feedback.state) {
                (_, TeleopState::Fault(r)) => TeleopState::Fault(r),
                (true, _) => TeleopState::Engaged,
                (false, _) => TeleopState::Idle,
            };
            if let (true, Motion::Toward { pose, .. }) = (command.enabled, command.motion) {
                if pose.translation.vector.norm() <= self.refuse_beyond_m {
                    self.feedback.target = pose;
                }
            }
        }
    }

    /// A held player whose hold was seen released with the core up (as an operator
    /// does before pressing).
    fn held_player() -> PlaylistPlayer {
        let mut player =
            PlaylistPlayer::new(&playlist(), &Isometry3::identity(), Hold::Held, (1e-3, 0.1))
                .unwrap();
        player.command(Duration::ZERO, &held(false), &FakeCore::new().feedback);
        player
    }

    fn run(
        player: &mut PlaylistPlayer,
        core: &mut FakeCore,
        ticks: u32,
        hold: impl Fn(u32) -> bool,
        start: u32,
    ) -> Vec<(u32, usize, VisitEvent)> {
        let mut events = Vec::new();
        for k in start..start + ticks {
            let command = player.command(TICK * k, &held(hold(k)), &core.feedback);
            if let Some((visit, event)) = player.tick().event {
                events.push((k, visit, event));
            }
            core.apply(&command);
        }
        events
    }

    #[test]
    fn a_hold_held_since_before_the_board_was_up_moves_nothing_until_pressed_again() {
        let mut player =
            PlaylistPlayer::new(&playlist(), &Isometry3::identity(), Hold::Held, (1e-3, 0.1))
                .unwrap();
        let starting = CoreFeedback {
            state: TeleopState::Starting,
            target: Isometry3::identity(),
        };
        let idle = CoreFeedback {
            state: TeleopState::Idle,
            ..starting
        };
        assert!(!player.command(TICK, &held(true), &starting).enabled);
        for k in 2..10 {
            let c = player.command(TICK * k, &held(true), &idle);
            assert!(!c.enabled, "held through the start: no motion at tick {k}");
        }
        assert!(!player.command(TICK * 10, &held(false), &idle).enabled);
        assert!(player.command(TICK * 11, &held(true), &idle).enabled);
        // Through a fault: a release and a fresh press again.
        let fault = CoreFeedback {
            state: TeleopState::Fault(crate::teleop::FaultReason::TelemetryStale),
            ..starting
        };
        player.command(TICK * 12, &held(true), &fault);
        assert!(!player.command(TICK * 13, &held(true), &idle).enabled);
        assert!(!player.command(TICK * 14, &held(false), &idle).enabled);
        assert!(player.command(TICK * 15, &held(true), &idle).enabled);
    }

    #[test]
    fn visits_go_round_by_round_relative_to_home() {
        let home = Isometry3::translation(0.0, 0.0, 0.04);
        let visits = playlist().visits(&home);
        let labels: Vec<_> = visits.iter().map(|v| v.label.as_str()).collect();
        assert_eq!(labels, ["neutral", "x+1", "pass", "x+1"]);
        assert_eq!(visits[3].round, 1);
        let x = visits[1].target.translation.vector;
        assert!((x - Vector3::new(1e-3, 0.0, 0.04)).norm() < 1e-12);
        assert!((visits[2].target.rotation.angle() - 2f64.to_radians()).abs() < 1e-12);
    }

    #[test]
    fn a_held_playlist_measures_each_pose_at_the_end_of_its_dwell() {
        let mut player = held_player();
        let mut core = FakeCore::new();
        let events = run(&mut player, &mut core, 60, |_| true, 0);
        let kinds: Vec<_> = events.iter().map(|e| (e.1, e.2)).collect();
        assert_eq!(
            kinds,
            [
                (0, VisitEvent::Arrived),
                (0, VisitEvent::Measured),
                (1, VisitEvent::Arrived),
                (1, VisitEvent::Measured),
                (2, VisitEvent::Arrived),
                (2, VisitEvent::Passed),
                (3, VisitEvent::Arrived),
                (3, VisitEvent::Measured),
            ]
        );
        // Arrived on tick k, dwell 0.4 s = 10 ticks.
        assert_eq!(events[1].0 - events[0].0, 10);
        assert!(player.is_finished());
        let stop = player.command(TICK * 61, &held(true), &core.feedback);
        assert!(!stop.enabled);
    }

    #[test]
    fn the_measurement_window_is_the_last_part_of_the_dwell() {
        let mut player = held_player();
        let mut core = FakeCore::new();
        let mut measuring = Vec::new();
        for k in 0..12 {
            let command = player.command(TICK * k, &held(true), &core.feedback);
            measuring.push(player.tick().measuring);
            core.apply(&command);
        }
        // Arrives on tick 1 (the core engaged on tick 0); the window is ticks 6..=10.
        let window: Vec<_> = (0..12).filter(|&k| measuring[k]).collect();
        assert_eq!(window, [6, 7, 8, 9, 10]);
    }

    #[test]
    fn a_release_pauses_and_restarts_the_dwell_and_nothing_moves_meanwhile() {
        let mut player = held_player();
        let mut core = FakeCore::new();
        let before = run(&mut player, &mut core, 5, |_| true, 0);
        assert_eq!(before, [(1, 0, VisitEvent::Arrived)]);
        for k in 5..9 {
            let command = player.command(TICK * k, &held(false), &core.feedback);
            assert!(!command.enabled);
            assert!(matches!(command.motion, Motion::Velocity(t) if t.is_zero()));
            if k == 5 {
                assert_eq!(player.tick().event, Some((0, VisitEvent::Interrupted)));
            }
            core.apply(&command);
        }
        // Re-arrives on the second held tick (the core engages on the first) and
        // dwells a full 0.4 s again.
        let after = run(&mut player, &mut core, 12, |_| true, 9);
        assert_eq!(
            after,
            [(10, 0, VisitEvent::Arrived), (20, 0, VisitEvent::Measured)]
        );
    }

    #[test]
    fn bench_mode_waits_for_the_core_caps_the_speed_and_ends_on_a_fault() {
        let bench = Hold::Bench {
            linear_m_s: 0.5e-3,
            angular_rad_s: 0.05,
        };
        let mut player =
            PlaylistPlayer::new(&playlist(), &Isometry3::identity(), bench, (1e-3, 0.1)).unwrap();
        let starting = CoreFeedback {
            state: TeleopState::Starting,
            target: Isometry3::identity(),
        };
        assert!(!player.command(TICK, &held(false), &starting).enabled);
        let idle = CoreFeedback {
            state: TeleopState::Idle,
            ..starting
        };
        let moving = player.command(TICK * 2, &held(false), &idle);
        assert!(moving.enabled);
        let Motion::Toward {
            linear_m_s,
            angular_rad_s,
            ..
        } = moving.motion
        else {
            panic!("a playlist moves towards poses");
        };
        assert_eq!((linear_m_s, angular_rad_s), (0.5e-3, 0.05));
        let fault = CoreFeedback {
            state: TeleopState::Fault(crate::teleop::FaultReason::TelemetryStale),
            ..starting
        };
        let braked = player.command(TICK * 3, &held(false), &fault);
        assert!(!braked.enabled);
        assert!(player.is_finished() && player.is_aborted());
    }

    #[test]
    fn a_pose_the_core_never_reaches_is_given_up_and_the_next_one_played() {
        let mut player = held_player();
        let mut core = FakeCore::new();
        core.refuse_beyond_m = 0.5e-3;
        let events = run(&mut player, &mut core, 80, |_| true, 0);
        let x_plus = events.iter().find(|e| e.1 == 1).map(|e| e.2);
        assert_eq!(x_plus, Some(VisitEvent::Unreachable));
        // Given up 1 s (25 ticks) after the last progress, then "pass" is played.
        assert!(events.iter().any(|e| e.1 == 2 && e.2 == VisitEvent::Passed));
    }

    #[test]
    fn a_fault_while_held_pauses_until_cleared_and_the_clear_request_passes_through() {
        let mut player = held_player();
        let fault = CoreFeedback {
            state: TeleopState::Fault(crate::teleop::FaultReason::TelemetryStale),
            target: Isometry3::identity(),
        };
        let clear = OperatorCommand {
            clear_fault: true,
            ..held(false)
        };
        let command = player.command(TICK, &clear, &fault);
        assert!(command.clear_fault && !command.enabled);
        assert!(!player.is_finished());
        assert_eq!(player.tick().phase, Phase::Moving);
    }

    #[test]
    fn poses_given_by_their_legs_become_the_poses_the_model_finds_for_them() {
        let mut playlist: Playlist = toml::from_str(
            "[[pose]]\nlabel = \"up\"\nlegs_mm = [1, 1, 1, 1, 1, 1]\n[[pose]]\nlabel = \"x\"\noffset_mm = [1, 0, 0]",
        )
        .unwrap();
        playlist.validate().unwrap();
        let home = Isometry3::translation(0.0, 0.0, 0.04);
        // A stand-in model: equal legs lift the platform by as much, turned 3 deg.
        let placed = |legs: &[f64; LEGS]| {
            Ok(Isometry3::from_parts(
                Translation3::new(0.0, 0.0, 0.04 + legs[0]),
                UnitQuaternion::from_scaled_axis(Vector3::z() * 3f64.to_radians()),
            ))
        };
        playlist.resolve_legs(&home, placed).unwrap();
        let visits = playlist.visits(&home);
        let up = visits[0].target;
        assert!((up.translation.vector - Vector3::new(0.0, 0.0, 0.041)).norm() < 1e-15);
        assert!((up.rotation.angle() - 3f64.to_radians()).abs() < 1e-12);
        assert!((visits[1].target.translation.x - 0.001).abs() < 1e-15);
        let mut unplaceable = playlist.clone();
        unplaceable.poses[1].legs_mm = Some([50.0; LEGS]);
        unplaceable.poses[1].offset_mm = [0.0; 3];
        let refused = unplaceable.resolve_legs(&home, |_| Err("no equilibrium".into()));
        assert_eq!(refused, Err((1, "no equilibrium".into())));
    }

    #[test]
    fn a_player_of_an_unchecked_playlist_is_refused_not_a_panic() {
        let mut bad = playlist();
        bad.measure_s = f64::NAN;
        let refused = PlaylistPlayer::new(&bad, &Isometry3::identity(), Hold::Held, (1e-3, 0.1));
        assert_eq!(refused.unwrap_err().key, "measure_s");
        bad.measure_s = 0.2;
        bad.poses[1].dwell_s = Some(-1.0);
        assert_eq!(bad.visits(&Isometry3::identity())[1].dwell, Duration::ZERO);
    }

    #[test]
    fn bad_playlists_name_the_key() {
        let bad = |text: &str| {
            let p: Playlist = toml::from_str(text).unwrap();
            p.validate().unwrap_err().key
        };
        assert_eq!(bad("pose = []"), "pose");
        assert_eq!(bad("measure_s = nan\n[[pose]]\nlabel = \"a\""), "measure_s");
        assert_eq!(bad("[[pose]]\nlabel = \"a,b\""), "pose.label");
        assert_eq!(
            bad("[[pose]]\nlabel = \"a\"\noffset_mm = [1e9, 0, 0]"),
            "pose.offset_mm"
        );
        assert_eq!(
            bad("[[pose]]\nlabel = \"a\"\nrotation_deg = [200, 0, 0]"),
            "pose.rotation_deg"
        );
        assert_eq!(
            bad("[[pose]]\nlabel = \"a\"\ndwell_s = 0.1"),
            "pose.dwell_s"
        );
        assert_eq!(bad("[[pose]]\nlabel = \"a\"\nrepeats = 0"), "pose.repeats");
        assert_eq!(
            bad("[[pose]]\nlabel = \"a\"\nlegs_mm = [1, 0, 0, 0, 0, 0]\noffset_mm = [1, 0, 0]"),
            "pose.legs_mm"
        );
        assert_eq!(
            bad("[[pose]]\nlabel = \"a\"\nlegs_mm = [1, 0, 0, 0, 0, inf]"),
            "pose.legs_mm"
        );
        let p: Playlist =
            toml::from_str("[[pose]]\nlabel = \"a\"\n[[pose]]\nlabel = \"\"").unwrap();
        assert_eq!(p.failing_pose(), Some(1));
        assert!(toml::from_str::<Playlist>("[[pose]]\nlabel = \"a\"\nspeed = 1").is_err());
    }
}
