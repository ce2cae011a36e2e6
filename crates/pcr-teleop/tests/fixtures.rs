//! The shipped TOML fixtures load, validate and do what their comments say.

mod common;

use std::time::Duration;

use approx::assert_relative_eq;
use common::{Bench, StewartGough, TICK};
use pcr_teleop::input::gamepad::{AxisId, ButtonId, Gamepad, GamepadEvent, GamepadMapping};
use pcr_teleop::input::pose_stream::PoseStreamSettings;
use pcr_teleop::input::script::{ScriptPlayer, Timeline};
use pcr_teleop::input::spacemouse::SpaceMouseSettings;
use pcr_teleop::input::Motion;
use pcr_teleop::teleop::{Event, TeleopState};
use pcr_teleop::TeleopSettings;

fn fixture(name: &str) -> String {
    let path = format!("{}/tests/data/{name}", env!("CARGO_MANIFEST_DIR"));
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

fn twist_of(pad: &Gamepad, now: Duration) -> [f64; 6] {
    match pad.command(now).motion {
        Motion::Velocity(t) => t.components(),
        other => panic!("gamepads command velocities, not {other:?}"),
    }
}

#[test]
fn the_seed_mapping_moves_one_dof_per_button() {
    let mapping: GamepadMapping =
        toml::from_str(&fixture("gamepad-seed-six-buttons.toml")).unwrap();
    mapping.validate().unwrap();
    let mut pad = Gamepad::new(mapping);
    let t = Duration::from_secs(1);
    pad.handle(
        t,
        GamepadEvent::Button {
            button: ButtonId::RightTrigger2,
            pressed: true,
        },
    );
    pad.handle(
        t,
        GamepadEvent::Axis {
            axis: AxisId::LeftStickY,
            value: -1.0,
        },
    );
    assert_eq!(twist_of(&pad, t), [0.0; 6], "no DOF button held");
    let buttons = [
        ButtonId::South,
        ButtonId::East,
        ButtonId::West,
        ButtonId::North,
        ButtonId::LeftTrigger,
        ButtonId::RightTrigger,
    ];
    for (dof, button) in buttons.into_iter().enumerate() {
        pad.handle(
            t,
            GamepadEvent::Button {
                button,
                pressed: true,
            },
        );
        let twist = twist_of(&pad, t);
        for (i, v) in twist.iter().enumerate() {
            assert_eq!(
                *v < 0.0,
                i == dof,
                "button {button:?} moves DOF {dof} only: {twist:?}"
            );
        }
        pad.handle(
            t,
            GamepadEvent::Button {
                button,
                pressed: false,
            },
        );
    }
}

#[test]
fn the_xbox_mapping_drives_translation_from_the_left_stick() {
    let mapping: GamepadMapping = toml::from_str(&fixture("gamepad-xbox-analog.toml")).unwrap();
    mapping.validate().unwrap();
    let mut pad = Gamepad::new(mapping);
    let t = Duration::from_secs(1);
    pad.handle(
        t,
        GamepadEvent::Button {
            button: ButtonId::LeftTrigger2,
            pressed: true,
        },
    );
    pad.handle(
        t,
        GamepadEvent::Axis {
            axis: AxisId::LeftStickX,
            value: 1.0,
        },
    );
    pad.handle(
        t,
        GamepadEvent::Axis {
            axis: AxisId::RightStickY,
            value: 1.0,
        },
    );
    let twist = twist_of(&pad, t);
    assert_relative_eq!(twist[0], 0.003);
    assert_relative_eq!(twist[3], -15f64.to_radians());
}

#[test]
fn device_fixtures_load_and_validate() {
    let spacemouse: SpaceMouseSettings = toml::from_str(&fixture("spacemouse.toml")).unwrap();
    spacemouse.validate().unwrap();
    assert_eq!(spacemouse, SpaceMouseSettings::default());
    let pose: PoseStreamSettings = toml::from_str(&fixture("pose-stream.toml")).unwrap();
    pose.validate().unwrap();
    assert_eq!(pose.buttons.len(), 2);
}

#[test]
fn the_teleop_section_spells_out_the_defaults() {
    let full: TeleopSettings = toml::from_str(&fixture("teleop.toml")).unwrap();
    full.validate().unwrap();
    assert_eq!(full, TeleopSettings::with_gripper(common::gripper()));
    let minimal = "[gripper]\npulley_diameter_mm = [4.0, 4.0]\ncable_legs = [0, 1, 3, 4]\n";
    let minimal: TeleopSettings = toml::from_str(minimal).unwrap();
    assert_eq!(minimal, full);
}

#[test]
fn misspelt_keys_and_bad_values_are_refused() {
    let misspelt = fixture("teleop.toml").replace("strain_limit", "strain_limt");
    let err = toml::from_str::<TeleopSettings>(&misspelt).unwrap_err();
    assert!(err.to_string().contains("strain_limt"), "{err}");
    let too_high = fixture("teleop.toml").replace("strain_limit = 0.025", "strain_limit = 0.1");
    let settings: TeleopSettings = toml::from_str(&too_high).unwrap();
    assert_eq!(settings.validate().map_err(|e| e.key), Err("strain_limit"));
    let bad_button = fixture("gamepad-xbox-analog.toml").replace("\"Select\"", "\"Selekt\"");
    assert!(toml::from_str::<GamepadMapping>(&bad_button).is_err());
}

#[test]
fn the_demo_session_runs_to_its_end_within_every_limit() {
    let timeline: Timeline = toml::from_str(&fixture("demo-session.toml")).unwrap();
    timeline.validate().unwrap();
    let mut player = ScriptPlayer::new(timeline);
    let mut bench = Bench::new(StewartGough::new());
    bench.connect();
    let referee = StewartGough::new();
    let map = common::gripper().cable_map();
    let limits = *bench.core.limits();
    let (mut max_x, mut max_jaw, mut engaged_ticks) = (0.0f64, [0.0f64; 2], 0);
    let mut jaws_before = [0.0; 2];
    while !player.is_finished(bench.now) {
        let command = player.command(bench.now + TICK);
        let out = bench.tick(command);
        assert!(
            !matches!(out.state, TeleopState::Fault(_)),
            "{:?}",
            out.events
        );
        assert!(
            !out.events
                .iter()
                .any(|e| matches!(e, Event::StepRejected(_))),
            "{:?}",
            out.events
        );
        let Some(s) = out.setpoints() else {
            // Braked at the measured position until the script first engages.
            assert_eq!(engaged_ticks, 0);
            continue;
        };
        assert!(referee
            .strain(&out.target)
            .iter()
            .all(|e| *e <= limits.strain_limit));
        // Jaw angles realised by the cables stay put unless the jaws are commanded.
        let realised = map.jaw_angles(&s.legs_m, &s.cables_m);
        if s.jaw_rad == jaws_before {
            assert_relative_eq!(realised[0], jaws_before[0], epsilon = 1e-12);
            assert_relative_eq!(realised[1], jaws_before[1], epsilon = 1e-12);
        }
        jaws_before = s.jaw_rad;
        max_x = max_x.max(out.target.translation.x);
        max_jaw = [max_jaw[0].max(s.jaw_rad[0]), max_jaw[1].max(s.jaw_rad[1])];
        engaged_ticks += usize::from(out.state == TeleopState::Engaged);
    }
    assert_relative_eq!(max_x, 0.0032, epsilon = 1e-9);
    assert_relative_eq!(max_jaw[0], 80f64.to_radians(), epsilon = 1e-9);
    assert_relative_eq!(max_jaw[1], 45f64.to_radians(), epsilon = 1e-9);
    assert!(engaged_ticks > 500, "engaged for {engaged_ticks} ticks");
    // Every move was undone: back home, jaws closed.
    let end = bench.core.target();
    assert!((end.translation.vector - common::home().translation.vector).norm() < 1e-4);
    assert!(end.rotation.angle() < 1e-3);
    assert_eq!(bench.core.jaw_angles(), [0.0, 0.0]);
}
