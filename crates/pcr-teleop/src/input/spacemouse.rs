//! 3Dconnexion SpaceMouse through spacenavd's socket protocol.
//!
//! spacenavd sends fixed 32-byte packets of eight native-endian `i32`: type 0 is
//! motion `[0, x, y, z, rx, ry, rz, period_ms]`, type 1 a button press and type 2 a
//! release `[1|2, button, ...]`. The device only reports while it is deflected and
//! some devices never send a final zero, so motion not refreshed within
//! `static_timeout_ms` counts as zero ("zero when static"). Buttons persist until
//! released or until the daemon reports the socket gone ([`SpaceMouse::disconnect`]).

use std::time::Duration;

use serde::Deserialize;
use thiserror::Error;

use super::buttons::{ActiveRoles, ButtonAssignment, ButtonRole, HeldButtons, Toggle};
use super::check_fine_factor;
use super::{Freshness, Motion, OperatorCommand, VelocityScales};
use crate::settings_error::{check_range, SettingsError};

/// Bytes in one spacenavd packet.
pub const PACKET_LEN: usize = 32;

/// One decoded spacenavd event.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SpnavEvent {
    /// Puck deflection in device counts.
    Motion {
        /// Translation x, y, z.
        translation: [i32; 3],
        /// Rotation rx, ry, rz.
        rotation: [i32; 3],
        /// Milliseconds since the previous motion event, as spacenavd reports it.
        period_ms: i32,
    },
    /// A button changed.
    Button {
        /// Button number.
        button: u32,
        /// True on press, false on release.
        pressed: bool,
    },
}

/// A packet that is not a spacenavd event.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum SpnavError {
    /// The type word is not 0, 1 or 2.
    #[error("unknown spacenavd event type {0}")]
    UnknownType(i32),
    /// A button event with a negative button number.
    #[error("negative spacenavd button number {0}")]
    NegativeButton(i32),
}

/// Encodes eight words as one packet, as spacenavd sends it: the inverse of
/// [`decode_packet`], for stand-ins of spacenavd (tests and fakes).
pub fn encode_packet(words: [i32; 8]) -> [u8; PACKET_LEN] {
    let mut packet = [0u8; PACKET_LEN];
    for (chunk, word) in packet.chunks_exact_mut(4).zip(words) {
        chunk.copy_from_slice(&word.to_ne_bytes());
    }
    packet
}

/// Decodes one 32-byte packet.
pub fn decode_packet(packet: &[u8; PACKET_LEN]) -> Result<SpnavEvent, SpnavError> {
    let mut words = [0i32; 8];
    for (word, chunk) in words.iter_mut().zip(packet.chunks_exact(4)) {
        *word = i32::from_ne_bytes([chunk[0], chunk[1], chunk[2], chunk[3]]);
    }
    match words[0] {
        0 => Ok(SpnavEvent::Motion {
            translation: [words[1], words[2], words[3]],
            rotation: [words[4], words[5], words[6]],
            period_ms: words[7],
        }),
        kind @ (1 | 2) => {
            let button =
                u32::try_from(words[1]).map_err(|_| SpnavError::NegativeButton(words[1]))?;
            Ok(SpnavEvent::Button {
                button,
                pressed: kind == 1,
            })
        }
        other => Err(SpnavError::UnknownType(other)),
    }
}

/// Cuts a byte stream (however the socket splits it) into 32-byte packets.
#[derive(Debug, Clone, Default)]
pub struct SpnavFramer {
    pending: Vec<u8>,
}

impl SpnavFramer {
    /// Appends received bytes and decodes every complete packet, in order.
    pub fn push(&mut self, bytes: &[u8]) -> Vec<Result<SpnavEvent, SpnavError>> {
        self.pending.extend_from_slice(bytes);
        let complete = self.pending.len() / PACKET_LEN * PACKET_LEN;
        let events = self.pending[..complete]
            .chunks_exact(PACKET_LEN)
            .map(|chunk| {
                let mut packet = [0u8; PACKET_LEN];
                packet.copy_from_slice(chunk);
                decode_packet(&packet)
            })
            .collect();
        self.pending.drain(..complete);
        events
    }

    /// Bytes of a packet begun but not complete: what a stream that ends now cuts off.
    pub fn pending_len(&self) -> usize {
        self.pending.len()
    }
}

/// A twist component a device axis drives.
#[allow(missing_docs)] // x, y, z, rx, ry, rz are the documentation
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Dof {
    X,
    Y,
    Z,
    Rx,
    Ry,
    Rz,
}

/// SpaceMouse settings.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpaceMouseSettings {
    /// Readings with magnitude up to this many counts are zero. Default 15.
    #[serde(default = "default_deadband")]
    pub deadband_counts: i32,
    /// Deflection (counts) that commands the full configured speed; larger readings
    /// saturate. Default 350, the SpaceNavigator's usual full scale.
    #[serde(default = "default_full_scale")]
    pub full_scale_counts: f64,
    /// Motion not refreshed for this long is zero, ms. Default 100.
    #[serde(default = "default_static_timeout_ms")]
    pub static_timeout_ms: u64,
    /// Speed factor in fine mode, in (0, 1]. Default 0.2.
    #[serde(default = "super::default_fine_factor")]
    pub fine_factor: f64,
    /// The robot DOF each device axis (x, y, z, rx, ry, rz in spacenavd's order)
    /// drives. Default: the same order.
    #[serde(default = "default_axis_map")]
    pub axis_map: [Dof; 6],
    /// Reverse each device axis. Default: none.
    #[serde(default)]
    pub invert: [bool; 6],
    /// Full-deflection speeds.
    #[serde(default)]
    pub scale: VelocityScales,
    /// Button roles. Default: button 0 deadman, button 1 fine toggle.
    #[serde(default = "default_buttons")]
    pub buttons: Vec<ButtonAssignment>,
}

fn default_deadband() -> i32 {
    15
}
fn default_full_scale() -> f64 {
    350.0
}
fn default_static_timeout_ms() -> u64 {
    100
}
fn default_axis_map() -> [Dof; 6] {
    [Dof::X, Dof::Y, Dof::Z, Dof::Rx, Dof::Ry, Dof::Rz]
}
fn default_buttons() -> Vec<ButtonAssignment> {
    vec![
        ButtonAssignment {
            button: 0,
            role: ButtonRole::Deadman,
        },
        ButtonAssignment {
            button: 1,
            role: ButtonRole::FineToggle,
        },
    ]
}

impl Default for SpaceMouseSettings {
    fn default() -> Self {
        Self {
            deadband_counts: default_deadband(),
            full_scale_counts: default_full_scale(),
            static_timeout_ms: default_static_timeout_ms(),
            fine_factor: super::default_fine_factor(),
            axis_map: default_axis_map(),
            invert: [false; 6],
            scale: VelocityScales::default(),
            buttons: default_buttons(),
        }
    }
}

impl SpaceMouseSettings {
    /// Checks ranges and that `axis_map` names every DOF once.
    pub fn validate(&self) -> Result<(), SettingsError> {
        check_range(
            "deadband_counts",
            f64::from(self.deadband_counts),
            0.0,
            10_000.0,
            "a count in [0, 10000]",
        )?;
        check_range(
            "full_scale_counts",
            self.full_scale_counts,
            f64::from(self.deadband_counts) + 1.0,
            1e6,
            "a count above deadband_counts",
        )?;
        crate::settings::check_stale_timeout("static_timeout_ms", self.static_timeout_ms)?;
        check_fine_factor(self.fine_factor)?;
        let all = default_axis_map();
        if !all.iter().all(|d| self.axis_map.contains(d)) {
            return Err(SettingsError::new(
                "axis_map",
                format!(
                    "{:?} must name each of x, y, z, rx, ry, rz once",
                    self.axis_map
                ),
            ));
        }
        self.scale.validate().map_err(|e| e.within("scale"))
    }
}

/// The live state of a SpaceMouse.
#[derive(Debug, Clone)]
pub struct SpaceMouse {
    settings: SpaceMouseSettings,
    axes: [i32; 6],
    held: HeldButtons<u32>,
    fine: Toggle,
    motion_freshness: Freshness,
}

impl SpaceMouse {
    /// A SpaceMouse at rest with nothing held.
    pub fn new(settings: SpaceMouseSettings) -> Self {
        let timeout = Duration::from_millis(settings.static_timeout_ms);
        Self {
            settings,
            axes: [0; 6],
            held: HeldButtons::default(),
            fine: Toggle::default(),
            motion_freshness: Freshness::new(timeout),
        }
    }

    /// Applies one event received at `now`.
    pub fn handle(&mut self, now: Duration, event: SpnavEvent) {
        match event {
            SpnavEvent::Motion {
                translation,
                rotation,
                ..
            } => {
                self.axes = [
                    translation[0],
                    translation[1],
                    translation[2],
                    rotation[0],
                    rotation[1],
                    rotation[2],
                ];
                self.motion_freshness.touch(now);
            }
            SpnavEvent::Button { button, pressed } => {
                self.held.set(button, pressed);
                let fine_held = self.roles().fine_toggle;
                self.fine.update(fine_held);
            }
        }
    }

    /// The socket went away: everything is released.
    pub fn disconnect(&mut self) {
        self.axes = [0; 6];
        self.held.clear();
        self.fine.update(false);
        self.motion_freshness.reset();
    }

    /// The settings the device is read with.
    pub fn settings(&self) -> &SpaceMouseSettings {
        &self.settings
    }

    /// True while `button` is held.
    pub fn is_held(&self, button: u32) -> bool {
        self.held.is_held(button)
    }

    /// True while a button with the deadman role is held (whatever the motion).
    pub fn deadman_held(&self) -> bool {
        self.roles().deadman
    }

    /// The six readings at `now` as the device sent them (x, y, z, rx, ry, rz, counts;
    /// before the dead band, the inversions and the axis map), for a reader that judges
    /// them otherwise than [`SpaceMouse::command`] (the bring-up jog); `None` when motion
    /// has not been refreshed within `static_timeout_ms` (at rest) or since a disconnect.
    pub fn readings(&self, now: Duration) -> Option<[i32; 6]> {
        self.motion_freshness.is_fresh(now).then_some(self.axes)
    }

    /// The command at `now`.
    pub fn command(&self, now: Duration) -> OperatorCommand {
        let roles = self.roles();
        if !roles.deadman {
            return OperatorCommand {
                clear_fault: roles.clear_fault,
                zero_forces: roles.zero_forces,
                toggle_stiffness: roles.toggle_stiffness,
                ..OperatorCommand::stop()
            };
        }
        let factor = if self.fine.is_on() {
            self.settings.fine_factor
        } else {
            1.0
        };
        let unit = if self.motion_freshness.is_fresh(now) {
            self.unit_readings()
        } else {
            [0.0; 6]
        };
        OperatorCommand {
            enabled: true,
            motion: Motion::Velocity(self.settings.scale.twist(unit, factor)),
            jaws: roles.jaw_commands(self.settings.scale.jaw_rad_s(factor)),
            clear_fault: false,
            go_home: roles.go_home,
            zero_forces: false,
            toggle_stiffness: roles.toggle_stiffness,
        }
    }

    fn roles(&self) -> ActiveRoles {
        ActiveRoles::from_held(&self.settings.buttons, |b| self.held.is_held(b))
    }

    /// Per robot DOF, the deadbanded reading normalised to [-1, 1].
    fn unit_readings(&self) -> [f64; 6] {
        let s = &self.settings;
        let mut unit = [0.0; 6];
        for (i, raw) in self.axes.iter().enumerate() {
            let band = s.deadband_counts;
            let magnitude = raw.saturating_abs();
            let v = if magnitude <= band {
                0.0
            } else {
                let scaled = f64::from(magnitude - band) / (s.full_scale_counts - f64::from(band));
                f64::from(raw.signum()) * scaled.min(1.0)
            };
            unit[s.axis_map[i] as usize] += if s.invert[i] { -v } else { v };
        }
        unit
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn packet(words: [i32; 8]) -> [u8; PACKET_LEN] {
        encode_packet(words)
    }

    fn motion(t: [i32; 3], r: [i32; 3]) -> SpnavEvent {
        SpnavEvent::Motion {
            translation: t,
            rotation: r,
            period_ms: 16,
        }
    }

    #[test]
    fn decodes_motion_press_and_release() {
        assert_eq!(
            decode_packet(&packet([0, 10, -20, 30, -40, 50, -60, 16])),
            Ok(SpnavEvent::Motion {
                translation: [10, -20, 30],
                rotation: [-40, 50, -60],
                period_ms: 16
            })
        );
        assert_eq!(
            decode_packet(&packet([1, 3, 0, 0, 0, 0, 0, 0])),
            Ok(SpnavEvent::Button {
                button: 3,
                pressed: true
            })
        );
        assert_eq!(
            decode_packet(&packet([2, 3, 0, 0, 0, 0, 0, 0])),
            Ok(SpnavEvent::Button {
                button: 3,
                pressed: false
            })
        );
        assert_eq!(
            decode_packet(&packet([7, 0, 0, 0, 0, 0, 0, 0])),
            Err(SpnavError::UnknownType(7))
        );
        assert_eq!(
            decode_packet(&packet([1, -1, 0, 0, 0, 0, 0, 0])),
            Err(SpnavError::NegativeButton(-1))
        );
    }

    #[test]
    fn framer_reassembles_packets_split_anywhere() {
        let mut bytes = packet([1, 0, 0, 0, 0, 0, 0, 0]).to_vec();
        bytes.extend_from_slice(&packet([0, 1, 2, 3, 4, 5, 6, 7]));
        let mut framer = SpnavFramer::default();
        assert!(framer.push(&bytes[..5]).is_empty());
        let first = framer.push(&bytes[5..40]);
        assert_eq!(
            first,
            vec![Ok(SpnavEvent::Button {
                button: 0,
                pressed: true
            })]
        );
        assert_eq!(framer.pending_len(), 8);
        let second = framer.push(&bytes[40..]);
        assert_eq!(
            second,
            vec![Ok(motion([1, 2, 3], [4, 5, 6]).with_period(7))]
        );
        assert_eq!(framer.pending_len(), 0);
    }

    impl SpnavEvent {
        fn with_period(self, p: i32) -> Self {
            match self {
                SpnavEvent::Motion {
                    translation,
                    rotation,
                    ..
                } => SpnavEvent::Motion {
                    translation,
                    rotation,
                    period_ms: p,
                },
                other => other,
            }
        }
    }

    proptest::proptest! {
        #[test]
        fn any_split_of_the_stream_decodes_the_same_events(
            words in proptest::collection::vec(proptest::array::uniform8(0..3i32), 1..6),
            cuts in proptest::collection::vec(0..200usize, 0..8),
        ) {
            let bytes: Vec<u8> = words.iter().flat_map(|w| packet(*w)).collect();
            let whole = SpnavFramer::default().push(&bytes);
            let mut cuts: Vec<usize> = cuts.into_iter().map(|c| c % (bytes.len() + 1)).collect();
            cuts.sort_unstable();
            let mut framer = SpnavFramer::default();
            let mut pieces = Vec::new();
            let mut start = 0;
            for cut in cuts.into_iter().chain([bytes.len()]) {
                pieces.extend(framer.push(&bytes[start..cut]));
                start = cut;
            }
            proptest::prop_assert_eq!(pieces, whole);
        }
    }

    fn engaged(settings: SpaceMouseSettings) -> SpaceMouse {
        let mut m = SpaceMouse::new(settings);
        m.handle(
            Duration::ZERO,
            SpnavEvent::Button {
                button: 0,
                pressed: true,
            },
        );
        m
    }

    fn twist(c: &OperatorCommand) -> [f64; 6] {
        match c.motion {
            Motion::Velocity(t) => t.components(),
            other => panic!("a velocity device, not {other:?}"),
        }
    }

    #[test]
    fn deflection_is_deadbanded_scaled_and_saturated() {
        let mut m = engaged(SpaceMouseSettings::default());
        m.handle(Duration::ZERO, motion([15, 182, 1000], [0, 0, -182]));
        let t = twist(&m.command(Duration::ZERO));
        assert_eq!(t[0], 0.0);
        let fraction = (182.0 - 15.0) / (350.0 - 15.0);
        assert_relative_eq!(t[1], fraction * 0.002, epsilon = 1e-12);
        assert_relative_eq!(t[2], 0.002, epsilon = 1e-12);
        assert_relative_eq!(t[5], -fraction * 10f64.to_radians(), epsilon = 1e-12);
    }

    #[test]
    fn motion_goes_to_zero_when_the_device_stops_reporting() {
        let mut m = engaged(SpaceMouseSettings::default());
        m.handle(Duration::from_millis(0), motion([300, 0, 0], [0; 3]));
        assert!(twist(&m.command(Duration::from_millis(100)))[0] > 0.0);
        let later = m.command(Duration::from_millis(101));
        assert!(later.enabled, "the deadman is still held");
        assert_eq!(twist(&later), [0.0; 6]);
    }

    #[test]
    fn axis_map_and_inversion_reorient_the_device() {
        let settings = SpaceMouseSettings {
            axis_map: [Dof::X, Dof::Z, Dof::Y, Dof::Rx, Dof::Rz, Dof::Ry],
            invert: [false, true, false, false, false, false],
            ..SpaceMouseSettings::default()
        };
        let mut m = engaged(settings);
        m.handle(Duration::ZERO, motion([0, 350, 0], [0, 350, 0]));
        let t = twist(&m.command(Duration::ZERO));
        assert_relative_eq!(t[2], -0.002, epsilon = 1e-12);
        assert_relative_eq!(t[5], 10f64.to_radians(), epsilon = 1e-12);
    }

    #[test]
    fn no_deadman_or_disconnect_means_no_motion() {
        let mut m = engaged(SpaceMouseSettings::default());
        m.handle(Duration::ZERO, motion([300, 0, 0], [0; 3]));
        m.handle(
            Duration::ZERO,
            SpnavEvent::Button {
                button: 0,
                pressed: false,
            },
        );
        assert_eq!(m.command(Duration::ZERO), OperatorCommand::stop());
        let mut m = engaged(SpaceMouseSettings::default());
        m.disconnect();
        assert_eq!(m.command(Duration::ZERO), OperatorCommand::stop());
    }

    #[test]
    fn jaw_buttons_drive_the_jaws() {
        let settings = SpaceMouseSettings {
            buttons: vec![
                ButtonAssignment {
                    button: 0,
                    role: ButtonRole::Deadman,
                },
                ButtonAssignment {
                    button: 5,
                    role: ButtonRole::CloseJaw1,
                },
            ],
            ..SpaceMouseSettings::default()
        };
        let mut m = engaged(settings);
        m.handle(
            Duration::ZERO,
            SpnavEvent::Button {
                button: 5,
                pressed: true,
            },
        );
        let jaws = m.command(Duration::ZERO).jaws;
        assert_eq!(jaws[0], super::super::JawCommand::Rate(-45f64.to_radians()));
    }

    #[test]
    fn the_raw_readings_are_there_while_fresh_and_gone_after_a_disconnect() {
        let mut m = SpaceMouse::new(SpaceMouseSettings::default());
        assert_eq!(m.readings(Duration::ZERO), None, "no motion yet");
        m.handle(Duration::ZERO, motion([1, -2, 3], [-4, 5, -6]));
        assert_eq!(
            m.readings(Duration::from_millis(100)),
            Some([1, -2, 3, -4, 5, -6])
        );
        assert_eq!(m.readings(Duration::from_millis(101)), None, "at rest");
        assert!(!m.deadman_held());
        m.handle(
            Duration::ZERO,
            SpnavEvent::Button {
                button: 0,
                pressed: true,
            },
        );
        assert!(m.deadman_held() && m.is_held(0) && !m.is_held(1));
        m.handle(Duration::ZERO, motion([1, 0, 0], [0; 3]));
        m.disconnect();
        assert_eq!(m.readings(Duration::ZERO), None);
        assert!(!m.deadman_held());
    }

    #[test]
    fn axis_map_must_be_a_permutation() {
        let settings = SpaceMouseSettings {
            axis_map: [Dof::X; 6],
            ..SpaceMouseSettings::default()
        };
        assert_eq!(settings.validate().map_err(|e| e.key), Err("axis_map"));
        assert_eq!(SpaceMouseSettings::default().validate(), Ok(()));
    }
}
