//! The daemon's sections of the shipped gripper config, and the located errors of
//! each section.

#![allow(clippy::expect_used, clippy::unwrap_used)]

mod common;

use common::{assert_located, config_dir, error_of, gripper, line_of};
use pcr_config::session::LogFormat;
use pcr_config::{load_gamepad_mapping, load_session, load_timeline, parse};

#[test]
fn the_gripper_session_loads_with_every_section() {
    let (config, session) = load_session(config_dir().join("gripper-pcr.toml")).unwrap();
    assert_eq!(config.robot.name, "gripper-pcr");
    assert_eq!(session.teleop.tick_hz, 25.0);
    assert_eq!(session.teleop.gate.strain_limit, 0.025);
    assert_eq!(session.teleop.gripper.cable_legs, [0, 1, 3, 4]);
    assert_eq!(session.board.actuators.len(), 10);
    assert_eq!(session.link.baud, 115_200);
    assert_eq!(session.log.format, LogFormat::Text);
    assert_eq!(
        session.gamepad_mapping_file,
        Some(config_dir().join("gamepad-xbox-analog.toml"))
    );
    assert!(
        session.gamepad.is_none(),
        "read only when the input needs it"
    );
    let mut session = session;
    session.load_gamepad().unwrap();
    assert!(session.gamepad.is_some(), "the mapping file was loaded");
}

#[test]
fn a_session_loads_without_the_mapping_file_it_names_until_the_gamepad_needs_it() {
    let dir = std::env::temp_dir().join(format!("pcr-config-nopad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let config = dir.join("session.toml");
    std::fs::write(&config, gripper()).unwrap();
    let (_, mut session) = load_session(&config).expect("a script session needs no mapping");
    let err = session.load_gamepad().unwrap_err();
    assert!(
        matches!(&err, pcr_config::ConfigError::Read { file, .. }
            if *file == dir.join("gamepad-xbox-analog.toml")),
        "{err}"
    );
}

/// The error of the script `text`: file, line and key.
fn script_error(name: &str, text: &str) -> (usize, String, String) {
    let dir = std::env::temp_dir().join(format!("pcr-config-script-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join(name);
    std::fs::write(&file, text).unwrap();
    let err = load_timeline(&file).unwrap_err();
    let location = err.location().unwrap_or_else(|| panic!("{err}"));
    assert_eq!(location.file, file);
    (location.line, location.key.clone(), err.to_string())
}

#[test]
fn a_bad_script_step_is_reported_at_its_own_line() {
    let demo = std::fs::read_to_string(config_dir().join("demo-session.toml")).unwrap();
    // The fifth step (index 4) starts before the fourth.
    let early = demo.replacen("at_s = 4.0\n", "at_s = 3.0\n", 1);
    let (line, key, message) = script_error("early.toml", &early);
    assert_eq!(key, "step[4].at_s", "{message}");
    assert_eq!(line, line_of(&early, "at_s = 3.0\n"), "{message}");
    // A number that is not finite: the step's own [[step]] header.
    let nan = demo.replacen(
        "linear_mm_s = [0.0, 0.0, 2.0]",
        "linear_mm_s = [0.0, nan, 2.0]",
        1,
    );
    let (line, key, message) = script_error("nan.toml", &nan);
    assert_eq!(key, "step[4]", "{message}");
    let nan_line = line_of(&nan, "nan, 2.0");
    let header = nan
        .lines()
        .take(nan_line)
        .enumerate()
        .filter(|(_, l)| *l == "[[step]]");
    assert_eq!(line, header.last().unwrap().0 + 1, "{message}");
    // An end before the last step is the end's.
    let short = demo.replacen("end_s = 30.0", "end_s = 1.0", 1);
    let (line, key, _) = script_error("short.toml", &short);
    assert_eq!(key, "end_s");
    assert_eq!(line, line_of(&short, "end_s = 1.0"));
}

#[test]
fn robot_only_files_have_no_session_and_are_refused_as_one() {
    let path = config_dir().join("prototype-406.toml");
    assert!(pcr_config::load(&path).unwrap().session.is_none());
    let err = load_session(&path).unwrap_err();
    assert_eq!(err.location().unwrap().key, "teleop");
}

#[test]
fn shipped_mappings_and_the_demo_session_load() {
    for name in ["gamepad-xbox-analog.toml", "gamepad-seed-six-buttons.toml"] {
        load_gamepad_mapping(config_dir().join(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
    }
    let demo = load_timeline(config_dir().join("demo-session.toml")).unwrap();
    assert_eq!(demo.end_s, 30.0);
}

#[test]
fn a_teleop_value_out_of_range_is_located_in_its_subsection() {
    let text = gripper().replace("strain_limit = 0.025", "strain_limit = 0.1");
    assert_located(&text, "strain_limit = 0.1", "teleop.gate.strain_limit");
    // An unbounded stability margin would switch the check off.
    for off in ["1e9", "inf", "0.0"] {
        let line = format!("max_compliance_mm_per_n = {off}");
        let text = gripper().replace("max_compliance_mm_per_n = 5.0", &line);
        assert_located(&text, &line, "teleop.gate.max_compliance_mm_per_n");
    }
    let text = gripper().replace("tick_hz = 25.0", "tick_hz = 0.0");
    assert_located(&text, "tick_hz = 0.0", "teleop.tick_hz");
}

#[test]
fn force_sensing_settings_are_checked_and_located() {
    // Default: no load cells, the limit at 5 N.
    let session = load_session(config_dir().join("gripper-pcr.toml"))
        .unwrap()
        .1;
    assert!(!session.teleop.sensing.enabled());
    assert_eq!(session.teleop.sensing.force_limit_n, 5.0);
    let with = |body: &str| {
        format!(
            "{}\n[teleop.sensing]\nsource = \"board\"\n{body}\n",
            gripper()
        )
    };
    // A limit beyond where perforation starts, or none, would switch the check off.
    for off in ["8.0", "inf", "nan", "0.0"] {
        let line = format!("force_limit_n = {off}");
        assert_located(&with(&line), &line, "teleop.sensing.force_limit_n");
    }
    let line = "filter_cutoff_hz = 20.0";
    let message = assert_located(&with(line), line, "teleop.sensing.filter_cutoff_hz");
    assert!(message.contains("below half the tick rate"), "{message}");
    let line = "estimate_max_age_ms = 5000";
    assert_located(&with(line), line, "teleop.sensing.estimate_max_age_ms");
    for line in ["source = \"hx711\"", "source = \"daq\""] {
        // An unknown source; a DAQ source without its address.
        let text = with("").replace("source = \"board\"", line);
        assert_located(&text, line, "teleop.sensing.source");
    }
    let line = "daq_listen = \"10.0.0.2:7010\"";
    let text = with(line).replace("source = \"board\"", "source = \"daq\"");
    assert_located(&text, line, "teleop.sensing.daq_listen");
    let line = "force_limit = 3.0";
    assert_located(&with(line), line, "teleop.sensing.force_limit");
    // The board as the source needs a load cell under every leg.
    let third_leg_cell = "[board.actuators.load_cell]\ndout_pin = 26\nsck_pin = 27\ngain = 128\ncounts_per_n = 96555.0\noffset_counts = 0\nstale_ms = 125\n";
    let text = with("").replacen(third_leg_cell, "", 1);
    assert_ne!(text, with(""), "the edit must remove a cell");
    let message = assert_located(&text, "source = \"board\"", "teleop.sensing.source");
    assert!(message.contains("board.actuators[2]"), "{message}");
}

#[test]
fn stiffness_settings_are_checked_and_located() {
    let sensing = "\n[teleop.sensing]\nsource = \"board\"\n";
    let with = |body: &str| {
        format!(
            "{}{sensing}\n[teleop.stiffness]\ncompliance_scale = 3.0\n{body}\n",
            gripper()
        )
    };
    let session = parse(&config_dir().join("ok.toml"), &with("")).unwrap();
    let stiffness = session.session.unwrap().teleop.stiffness.unwrap();
    assert_eq!(stiffness.compliance_scale, Some(3.0));
    assert_eq!((stiffness.max_offset_mm, stiffness.start_on), (1.0, false));
    // No force sensing: no force to be compliant to.
    let text = with("").replace(sensing, "\n");
    let message = assert_located(&text, "[teleop.stiffness]", "teleop.stiffness");
    assert!(message.contains("[teleop.sensing]"), "{message}");
    // Stiffer than the robot (or as stiff) is not passive.
    for scale in ["1.0", "0.5", "nan", "100.0"] {
        let line = format!("compliance_scale = {scale}");
        let text = with("").replace("compliance_scale = 3.0", &line);
        assert_located(&text, &line, "teleop.stiffness.compliance_scale");
    }
    let both = "compliance_matrix_si = [[0.0, 0.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]]";
    assert_located(&with(both), both, "teleop.stiffness.compliance_matrix_si");
    for line in [
        "damping = 0.0",
        "damping = 1.5",
        "damping = \"fast\"",
        "max_offset_mm = 10.0",
        "max_offset_mm = inf",
        "max_offset_rate_mm_s = 50.0",
        "max_ofset_mm = 1.0",
    ] {
        let key = format!("teleop.stiffness.{}", line.split(' ').next().unwrap_or(""));
        assert_located(&with(line), line, &key);
    }
    // Left out, the compliance is named at the section (there is no line of its own).
    let text = with("").replace("compliance_scale = 3.0", "");
    let message = assert_located(&text, "[teleop.stiffness]", "teleop.stiffness");
    assert!(message.contains("compliance_scale"), "{message}");
    // Legs slower than the default offset rate (0.5 mm/s): the rate left at its default is
    // named in its own subsection, at the subsection's header.
    let slow = "leg_speed_mm_s = 0.4";
    let text = with("jog_speed_mm_s = 0.3").replace("leg_speed_mm_s = 5.0", slow);
    assert_ne!(
        text,
        with("jog_speed_mm_s = 0.3"),
        "the edit must slow the legs"
    );
    let text = text.replace("\njog_speed_mm_s = 0.3", "").replacen(
        "[teleop]\n",
        "[teleop]\njog_speed_mm_s = 0.3\n",
        1,
    );
    let message = assert_located(
        &text,
        "[teleop.stiffness]",
        "teleop.stiffness.max_offset_rate_mm_s",
    );
    assert!(message.contains("the legs' speed limit"), "{message}");
}

#[test]
fn an_unknown_teleop_key_is_located() {
    let text = gripper().replace(
        "max_bisections = 4",
        "max_bisections = 4\nmax_bisektions = 4",
    );
    assert_located(&text, "max_bisektions", "teleop.max_bisektions");
}

#[test]
fn board_errors_name_the_actuator_and_key() {
    let text = gripper().replacen("motor = 3\n", "motor = 12\n", 1);
    assert_located(&text, "motor = 12", "board.actuators[3].motor");
    let text = gripper().replace("watchdog_ms = 200", "watchdog_ms = 5");
    assert_located(&text, "watchdog_ms = 5", "board.watchdog_ms");
    let text = gripper().replacen("kp_per_mm = 2.0", "kp_per_mm = -1.0", 1);
    assert_located(&text, "kp_per_mm = -1.0", "board.leg.kp_per_mm");
    let text = gripper().replacen("oversample = 1\n", "oversample = 0\n", 1);
    assert_located(&text, "oversample = 0", "board.leg.oversample");
    let text = gripper().replacen("filter_ticks = 8\n", "filter_ticks = 17\n", 2);
    assert_located(&text, "filter_ticks = 17", "board.leg.filter_ticks");
    let text = gripper().replacen("hysteresis_um = 15\n", "hysteresis_um = 20000\n", 2);
    assert_located(&text, "hysteresis_um = 20000", "board.leg.hysteresis_um");
    let text = gripper().replacen("pot_margin_counts = 10\n", "pot_margin_counts = 128\n", 2);
    assert_located(
        &text,
        "pot_margin_counts = 128",
        "board.leg.pot_margin_counts",
    );
    // A calibration point inside the margin would itself read as an open wire.
    let text = gripper().replacen("adc_a = 100\n", "adc_a = 5\n", 1);
    assert_located(&text, "adc_a = 5", "board.actuators[0].adc_a");
}

#[test]
fn a_missing_board_section_is_named() {
    let start = gripper().find("[board]").unwrap();
    let text = gripper()[..start].to_owned();
    let (_, _, key, message) = error_of(&text);
    assert_eq!(key, "board", "{message}");
}

#[test]
fn link_errors_are_located() {
    let text = gripper().replace("ready_timeout_ms = 5000", "ready_timeout_ms = 1000");
    assert_located(&text, "ready_timeout_ms = 1000", "link.ready_timeout_ms");
    let text = gripper().replace("baud = 115200", "baud = \"fast\"");
    assert_located(&text, "baud = \"fast\"", "link.baud");
}

#[test]
fn input_device_errors_are_located() {
    let text = gripper().replace("fine_factor = 0.2", "fine_factor = 2.0");
    assert_located(&text, "fine_factor = 2.0", "input.spacemouse.fine_factor");
    let text = gripper().replace("jaw_deg_s = 45.0", "jaw_deg_s = -45.0");
    assert_located(&text, "jaw_deg_s = -45.0", "input.pose_stream.jaw_deg_s");
    let text = gripper().replace("flush_interval_ms = 1000", "flush_interval_ms = 0");
    assert_located(&text, "flush_interval_ms = 0", "record.flush_interval_ms");
    let text = gripper().replace("port = 8765", "port = 87650");
    assert_located(&text, "port = 87650", "live_view.port");
    let text = gripper().replace("format = \"text\"", "format = \"xml\"");
    assert_located(&text, "format = \"xml\"", "log.format");
}

#[test]
fn an_error_in_the_gamepad_mapping_file_names_that_file() {
    let dir = std::env::temp_dir().join(format!("pcr-config-session-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mapping = std::fs::read_to_string(config_dir().join("gamepad-xbox-analog.toml"))
        .unwrap()
        .replace("deadzone = 0.15", "deadzone = 0.99");
    std::fs::write(dir.join("pad.toml"), &mapping).unwrap();
    let text = gripper().replace("gamepad-xbox-analog.toml", "pad.toml");
    let config = parse(&dir.join("session.toml"), &text).unwrap();
    let err = config.session.unwrap().load_gamepad().unwrap_err();
    let location = err.location().unwrap();
    assert_eq!(location.file, dir.join("pad.toml"));
    assert_eq!(location.key, "deadzone");
    assert_eq!(location.line, line_of(&mapping, "deadzone = 0.99"));
}

#[test]
fn the_ik_model_is_read_and_an_unknown_one_is_located() {
    use pcr_teleop::settings::IkModel;
    let teleop = |text: &str| {
        let config = parse(&config_dir().join("bad.toml"), text).unwrap();
        config.session.unwrap().teleop
    };
    assert_eq!(
        teleop(&gripper()).ik_model,
        IkModel::Cosserat,
        "the default"
    );
    for (name, model) in [
        ("cosserat", IkModel::Cosserat),
        ("rigid_6", IkModel::Rigid6),
        ("rigid_18", IkModel::Rigid18),
        ("constant_jacobian", IkModel::ConstantJacobian),
    ] {
        let text = gripper().replace(
            "tick_hz = 25.0",
            &format!("tick_hz = 25.0\nik_model = \"{name}\""),
        );
        assert_eq!(teleop(&text).ik_model, model);
    }
    let text = gripper().replace("tick_hz = 25.0", "tick_hz = 25.0\nik_model = \"rigid_12\"");
    let message = assert_located(&text, "ik_model = ", "teleop.ik_model");
    assert!(message.contains("rigid_12"), "{message}");
}
