//! The emulated tracker: its truth is the perturbed robot composed with the markers as
//! docs/tracker.md says (checked against a composition written here, from the truth
//! file's own numbers and the model solved cold), its noise has the MicronTracker's RMS,
//! the true robot is not the model, and over OpenIGTLink on 127.0.0.1 a client sees the
//! two named streams fresh, stale when nothing solves or the markers are occluded, and
//! the poses of the plant the emulated board drives.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

mod common;
#[path = "../../pcr-igtl/tests/common/mod.rs"]
mod igtl;

use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use common::scenarios::drive_until_settled;
use common::{Client, PtyTransport};
use nalgebra::{Isometry3, Rotation3, Translation3, UnitQuaternion, Vector3, Vector6};
use pcr_board::{
    EmulatedTracker, Emulator, EmulatorOptions, Pacing, PlantSample, TrackerServer, TrackerStreams,
    TrueRobot,
};
use pcr_config::tracker::SHIPPED_TRACKER_TRUTH;
use pcr_config::TrackerTruth;
use pcr_igtl::{DeviceName, StreamState, TrackerClient, TrackerSettings};
use pcr_model::{scenario::cold_forward, Formulation, Robot, RobotParams, Solver, SolverOptions};

/// Generous bound on every wait; nothing here depends on a deadline being tight.
const LIMIT: Duration = Duration::from_secs(20);
/// Actuator position of every leg at home (`[teleop.actuators] leg_home_mm`), m.
const HOME_M: f64 = 0.005;
/// Leg configurations, actuator positions in mm from the retracted end: home, raised,
/// a bend, a twist.
const CONFIGURATIONS_MM: [[f64; 6]; 4] = [
    [5.0, 5.0, 5.0, 5.0, 5.0, 5.0],
    [6.5, 6.5, 6.5, 6.5, 6.5, 6.5],
    [6.2, 6.0, 5.0, 4.0, 3.8, 5.0],
    [5.4, 4.6, 5.4, 4.6, 5.4, 4.6],
];

fn model() -> RobotParams {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    pcr_config::load(root.join("config/gripper-pcr.toml"))
        .unwrap()
        .robot
        .params
}

/// The shipped truth file's text with its noise switched off.
fn quiet_truth_text() -> String {
    SHIPPED_TRACKER_TRUTH
        .replace("position_rms_mm = 0.2", "position_rms_mm = 0.0")
        .replace("orientation_rms_deg = 0.3", "orientation_rms_deg = 0.0")
}

fn truth(text: &str) -> TrackerTruth {
    pcr_config::parse_tracker_truth(Path::new("truth.toml"), text, 6).unwrap()
}

fn homes() -> [f64; 6] {
    [HOME_M; 6]
}

fn tracker(text: &str) -> EmulatedTracker {
    let truth = truth(text);
    let robot = TrueRobot::new(&model(), &truth, &homes(), Vector6::zeros()).unwrap();
    EmulatedTracker::new(robot, &truth)
}

fn positions_m(configuration_mm: &[f64; 6]) -> Vec<f64> {
    configuration_mm.iter().map(|mm| mm * 1e-3).collect()
}

/// The numbers at `section.key` of the truth file, read here with toml alone.
fn numbers(text: &str, section: &str, key: &str) -> Vec<f64> {
    let table: toml::Table = text.parse().unwrap();
    table[section][key]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_float().unwrap())
        .collect()
}

/// A section's pose written out: mm and XYZ Euler degrees, `Rx · Ry · Rz`.
fn pose_of_section(text: &str, section: &str) -> Isometry3<f64> {
    let p = numbers(text, section, "position_mm");
    let e: Vec<f64> = numbers(text, section, "euler_xyz_deg")
        .iter()
        .map(|d| d.to_radians())
        .collect();
    let rotation = Rotation3::from_axis_angle(&Vector3::x_axis(), e[0])
        * Rotation3::from_axis_angle(&Vector3::y_axis(), e[1])
        * Rotation3::from_axis_angle(&Vector3::z_axis(), e[2]);
    Isometry3::from_parts(
        Translation3::new(p[0] * 1e-3, p[1] * 1e-3, p[2] * 1e-3),
        UnitQuaternion::from_rotation_matrix(&rotation),
    )
}

/// The truth composed here: the model with the file's Young's modulus scale, solved
/// cold at `q = position - home + delta`, between the file's base and tip markers.
fn expected_markers(text: &str, positions_m: &[f64]) -> (Isometry3<f64>, Isometry3<f64>) {
    let table: toml::Table = text.parse().unwrap();
    let scale = table["robot"]["youngs_modulus_scale"].as_float().unwrap();
    let deltas = numbers(text, "robot", "rod_length_delta_mm");
    let mut params = model();
    params.rod.material.youngs_modulus_pa *= scale;
    let q: Vec<f64> = positions_m
        .iter()
        .zip(&deltas)
        .map(|(p, d)| p - HOME_M + d * 1e-3)
        .collect();
    let (state, _) = cold_forward(&Robot::new(params).unwrap(), &q).unwrap();
    let base = pose_of_section(text, "base_marker");
    (
        base,
        base * state.pose * pose_of_section(text, "ee_in_tip").inverse(),
    )
}

/// Distance and angle between two poses, m and rad.
fn apart(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    (
        (a.translation.vector - b.translation.vector).norm(),
        a.rotation.angle_to(&b.rotation),
    )
}

#[test]
fn without_noise_the_markers_are_the_truth_composed_at_every_leg_configuration() {
    let text = quiet_truth_text();
    let mut tracker = tracker(&text);
    for configuration in &CONFIGURATIONS_MM {
        let positions = positions_m(configuration);
        let measured = tracker.measure(&positions).unwrap();
        let (base, tip) = expected_markers(&text, &positions);
        for (got, want) in [(measured.base, base), (measured.tip, tip)] {
            let (distance, angle) = apart(&got, &want);
            assert!(
                distance < 1e-9 && angle < 1e-9,
                "{configuration:?}: {distance} m, {angle} rad"
            );
        }
    }
    let solves = tracker.solve_counts();
    assert_eq!(
        (solves.cold, solves.warm),
        (1, 3),
        "cold once, then warm: {solves:?}"
    );
}

/// RMS of the position error lengths (m) and of the rotation angles (rad).
fn rms_errors(measured: &[Isometry3<f64>], exact: &Isometry3<f64>) -> (f64, f64) {
    let n = measured.len() as f64;
    let (d2, a2) = measured.iter().fold((0.0, 0.0), |(d2, a2), pose| {
        let (d, a) = apart(pose, exact);
        (d2 + d * d, a2 + a * a)
    });
    ((d2 / n).sqrt(), (a2 / n).sqrt())
}

#[test]
fn with_the_shipped_noise_200_samples_scatter_with_the_microntrackers_rms() {
    let positions = positions_m(&CONFIGURATIONS_MM[2]);
    let exact = tracker(&quiet_truth_text()).measure(&positions).unwrap();
    let mut noisy = tracker(SHIPPED_TRACKER_TRUTH);
    let samples: Vec<_> = (0..200)
        .map(|_| noisy.measure(&positions).unwrap())
        .collect();
    // |e|^2 of an isotropic Gaussian is sigma^2 chi^2_3: the mean of 200 has a relative
    // standard deviation of sqrt(6 / 200) / 3 = 5.8 %, its square root 2.9 %. Four of
    // those: 11.5 %.
    let tolerance = 0.115;
    for (marker, exact) in [("base", exact.base), ("tip", exact.tip)] {
        let poses: Vec<_> = samples
            .iter()
            .map(|m| if marker == "base" { m.base } else { m.tip })
            .collect();
        let (position_rms, angle_rms) = rms_errors(&poses, &exact);
        eprintln!(
            "{marker}: {:.4} mm, {:.4} deg RMS",
            position_rms * 1e3,
            angle_rms.to_degrees()
        );
        assert!(
            (position_rms / 0.2e-3 - 1.0).abs() < tolerance,
            "{marker}: {position_rms} m RMS"
        );
        assert!(
            (angle_rms / 0.3f64.to_radians() - 1.0).abs() < tolerance,
            "{marker}: {} deg RMS",
            angle_rms.to_degrees()
        );
        // No bias: the mean of 200 error vectors has an RMS length of 0.2 mm / sqrt(200);
        // it stays within four of those.
        let mean = poses
            .iter()
            .map(|p| p.translation.vector - exact.translation.vector)
            .sum::<Vector3<f64>>()
            / 200.0;
        assert!(
            mean.norm() < 4.0 * 0.2e-3 / 200f64.sqrt(),
            "{marker}: {mean:?}"
        );
    }
    // The seed replays the samples exactly; another seed draws others.
    let mut again = tracker(SHIPPED_TRACKER_TRUTH);
    assert_eq!(again.measure(&positions), Some(samples[0]));
    let mut other = tracker(&SHIPPED_TRACKER_TRUTH.replace("seed = 13", "seed = 14"));
    assert_ne!(other.measure(&positions), Some(samples[0]));
}

#[test]
fn the_true_robot_is_not_the_model() {
    // The shipped rod length deltas (-0.06..+0.05 mm) put the end effector 0.24 to 0.26 mm
    // and 0.7 to 3.0 deg from where the model puts it (home 0.25 mm, 2.9 deg), in every
    // configuration here (the twist is what they move most): a calibration against this
    // truth has something to find, of the order of the seed's model errors (Table 3.7).
    let model = model();
    let truth = truth(SHIPPED_TRACKER_TRUTH);
    let mut true_robot = TrueRobot::new(&model, &truth, &homes(), Vector6::zeros()).unwrap();
    let robot = Robot::new(model).unwrap();
    for configuration in &CONFIGURATIONS_MM {
        let positions = positions_m(configuration);
        let q: Vec<f64> = positions.iter().map(|p| p - HOME_M).collect();
        let (modelled, _) = cold_forward(&robot, &q).unwrap();
        let true_pose = true_robot.end_effector(&positions).unwrap();
        let (distance, angle) = apart(&modelled.pose, &true_pose);
        eprintln!(
            "{configuration:?}: {:.4} mm, {:.4} deg",
            distance * 1e3,
            angle.to_degrees()
        );
        assert!(
            (0.2e-3..0.3e-3).contains(&distance),
            "{configuration:?}: {distance} m"
        );
        assert!(
            (0.5..3.5).contains(&angle.to_degrees()),
            "{configuration:?}: {} deg",
            angle.to_degrees()
        );
    }
}

/// The end-effector pose of `params` at `q` carrying `wrench`, solved cold.
fn loaded_pose(params: RobotParams, q: &[f64], wrench: Vector6<f64>) -> Isometry3<f64> {
    let mut solver = Solver::new(
        Robot::new(params).unwrap(),
        Formulation::ForwardQW,
        SolverOptions::default(),
    );
    let home = Isometry3::translation(0.0, 0.0, solver.robot().params().nominal_length_m);
    let mut knowns = solver.robot().straight_guess(home, q);
    knowns.wrench = wrench;
    solver.solve_cold(&knowns).unwrap().0.pose
}

#[test]
fn a_stiffer_true_rod_moves_the_robot_only_under_a_load_and_by_its_scale() {
    // The shipped modulus scale with the rods at the model's lengths.
    let text = SHIPPED_TRACKER_TRUTH.replace(
        "[0.05, -0.04, 0.03, -0.06, 0.01, 0.04]",
        "[0.0, 0.0, 0.0, 0.0, 0.0, 0.0]",
    );
    let scale = truth(&text).youngs_modulus_scale;
    assert_eq!(scale, 1.03);
    let positions = positions_m(&CONFIGURATIONS_MM[2]);
    let q: Vec<f64> = positions.iter().map(|p| p - HOME_M).collect();
    let unloaded = loaded_pose(model(), &q, Vector6::zeros());
    let mut free = TrueRobot::new(&model(), &truth(&text), &homes(), Vector6::zeros()).unwrap();
    let (distance, angle) = apart(&free.end_effector(&positions).unwrap(), &unloaded);
    assert!(
        distance < 1e-9 && angle < 1e-9,
        "unloaded: {distance} m, {angle} rad"
    );
    // 0.2 N sideways: the true rods deflect 1/1.03 of the model's (a linear response to
    // within the 0.5 % this allows).
    let push = Vector6::new(0.2, 0.0, 0.0, 0.0, 0.0, 0.0);
    let mut loaded = TrueRobot::new(&model(), &truth(&text), &homes(), push).unwrap();
    let true_deflection = apart(&loaded.end_effector(&positions).unwrap(), &unloaded).0;
    let model_deflection = apart(&loaded_pose(model(), &q, push), &unloaded).0;
    assert!(model_deflection > 1e-4, "{model_deflection} m");
    let ratio = model_deflection / true_deflection;
    eprintln!("0.2 N: model {model_deflection} m, true {true_deflection} m, ratio {ratio}");
    assert!(
        (ratio - scale).abs() < 0.005,
        "model / true deflection {ratio}"
    );
}

#[test]
fn legs_the_true_robot_cannot_take_give_no_pose_and_are_counted() {
    let mut tracker = tracker(&quiet_truth_text());
    assert!(tracker
        .measure(&positions_m(&CONFIGURATIONS_MM[0]))
        .is_some());
    // Too few positions (a plant without the legs) and legs far outside any stroke.
    assert!(tracker.measure(&[HOME_M; 3]).is_none());
    let folded = [40e-3, -30e-3, 40e-3, -30e-3, 40e-3, -30e-3];
    assert!(
        tracker.measure(&folded).is_none(),
        "no equilibrium expected"
    );
    let solves = tracker.solve_counts();
    assert_eq!(solves.failed, 2, "{solves:?}");
    assert_eq!(solves.warm_failed, 1, "{solves:?}");
    // The next reachable legs solve again.
    assert!(tracker
        .measure(&positions_m(&CONFIGURATIONS_MM[1]))
        .is_some());
}

/// A client of the tracker at `server` for `streams`, stale after 200 ms.
fn client(server: std::net::SocketAddr, streams: &[&DeviceName]) -> TrackerClient {
    let streams = streams.iter().map(|s| (*s).clone()).collect();
    TrackerClient::spawn(TrackerSettings::new(
        server.to_string(),
        streams,
        Duration::from_millis(200),
    ))
}

/// Polls `done` until it holds or [`LIMIT`] passes; whether it held.
async fn eventually(done: impl FnMut() -> bool) -> bool {
    igtl::eventually(LIMIT, done).await
}

/// The fresh pose of `stream` with device time `time_s`, once it arrives.
async fn fresh_pose_at(client: &TrackerClient, stream: &DeviceName, time_s: f64) -> Isometry3<f64> {
    let mut found = None;
    let arrived = eventually(|| {
        if let StreamState::Fresh {
            pose, device_time, ..
        } = client.stream(stream)
        {
            if device_time == igtl::at(time_s) {
                found = Some(pose);
            }
        }
        found.is_some()
    })
    .await;
    assert!(
        arrived,
        "{stream} at {time_s} s: {:?}",
        client.stream(stream)
    );
    found.unwrap()
}

/// A plant whose sample a test sets.
fn settable_plant(
    sample: PlantSample,
) -> (Arc<Mutex<PlantSample>>, impl FnMut() -> PlantSample + Send) {
    let shared = Arc::new(Mutex::new(sample));
    let source = Arc::clone(&shared);
    (shared, move || source.lock().unwrap().clone())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 1)]
async fn a_client_receives_the_truth_under_the_configured_names_with_the_emulator_time() {
    let text = quiet_truth_text();
    let start = PlantSample {
        time_s: 1.0,
        positions_m: positions_m(&CONFIGURATIONS_MM[0]),
    };
    let (plant, source) = settable_plant(start);
    let (base, tip) = (igtl::name("RobotBaseMarker"), igtl::name("GripperMarker"));
    let streams = TrackerStreams {
        rate_hz: 100.0,
        base_device: base.clone(),
        tip_device: tip.clone(),
        ..TrackerStreams::new("127.0.0.1:0".parse().unwrap()).unwrap()
    };
    let server = TrackerServer::start(tracker(&text), source, streams).unwrap();
    let client = client(server.local_addr(), &[&base, &tip]);
    for (k, configuration) in CONFIGURATIONS_MM.iter().enumerate() {
        let time_s = 2.0 + k as f64;
        let positions = positions_m(configuration);
        *plant.lock().unwrap() = PlantSample {
            time_s,
            positions_m: positions.clone(),
        };
        let (want_base, want_tip) = expected_markers(&text, &positions);
        for (stream, want) in [(&base, want_base), (&tip, want_tip)] {
            let got = fresh_pose_at(&client, stream, time_s).await;
            let (distance, angle) = apart(&got, &want);
            // float32 millimetres on the wire: well within 1 um and 1 urad.
            assert!(
                distance < 1e-6 && angle < 1e-6,
                "{stream} {configuration:?}: {distance} m, {angle} rad"
            );
        }
    }
    let counts = server.stop().unwrap();
    assert!(
        counts.streamed >= 4 && counts.unsolved == 0 && counts.occluded == 0,
        "{counts:?}"
    );
    assert_eq!(counts.clients, 1);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 1)]
async fn a_measurement_that_does_not_solve_is_not_sent_and_the_streams_go_stale() {
    let start = PlantSample {
        time_s: 1.0,
        positions_m: positions_m(&CONFIGURATIONS_MM[0]),
    };
    let (plant, source) = settable_plant(start);
    let streams = TrackerStreams {
        rate_hz: 50.0,
        ..TrackerStreams::new("127.0.0.1:0".parse().unwrap()).unwrap()
    };
    let (base, tip) = (streams.base_device.clone(), streams.tip_device.clone());
    assert_eq!(
        (base.as_str(), tip.as_str()),
        ("BaseMarkerToTracker", "TipMarkerToTracker")
    );
    let server = TrackerServer::start(tracker(&quiet_truth_text()), source, streams).unwrap();
    let client = client(server.local_addr(), &[&base, &tip]);
    fresh_pose_at(&client, &tip, 1.0).await;
    plant.lock().unwrap().positions_m.truncate(3);
    for stream in [&base, &tip] {
        let stale = eventually(|| matches!(client.stream(stream), StreamState::Stale { .. })).await;
        assert!(stale, "{stream}: {:?}", client.stream(stream));
    }
    let counts = server.counts();
    assert!(counts.unsolved > 0 && counts.streamed > 0, "{counts:?}");
    assert_eq!(counts.samples, counts.streamed + counts.unsolved);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 1)]
async fn occluded_markers_are_not_sent_from_their_time_on() {
    let sample = |time_s| PlantSample {
        time_s,
        positions_m: positions_m(&CONFIGURATIONS_MM[0]),
    };
    let (plant, source) = settable_plant(sample(1.0));
    let streams = TrackerStreams {
        rate_hz: 50.0,
        occluded_from_s: Some(3.0),
        ..TrackerStreams::new("127.0.0.1:0".parse().unwrap()).unwrap()
    };
    let tip = streams.tip_device.clone();
    let server = TrackerServer::start(tracker(&quiet_truth_text()), source, streams).unwrap();
    let client = client(server.local_addr(), &[&tip]);
    fresh_pose_at(&client, &tip, 1.0).await;
    *plant.lock().unwrap() = sample(3.0);
    assert!(eventually(|| matches!(client.stream(&tip), StreamState::Stale { .. })).await);
    let counts = server.stop().unwrap();
    assert!(counts.occluded > 0 && counts.unsolved == 0, "{counts:?}");
}

#[test]
fn a_rate_the_tracker_cannot_keep_is_refused() {
    for rate_hz in [0.0, -20.0, f64::NAN, 5000.0] {
        let streams = TrackerStreams {
            rate_hz,
            ..TrackerStreams::new("127.0.0.1:0".parse().unwrap()).unwrap()
        };
        let source = || PlantSample::default();
        let started = TrackerServer::start(tracker(&quiet_truth_text()), source, streams);
        assert!(started.is_err(), "{rate_hz} Hz");
    }
}

/// Leg targets (um) with the jaw cables where the plant starts them.
fn targets_um(configuration_mm: &[f64; 6]) -> Vec<i32> {
    let mut targets: Vec<i32> = configuration_mm
        .iter()
        .map(|mm| (mm * 1e3).round() as i32)
        .collect();
    targets.extend([25_000; 4]);
    targets
}

#[tokio::test(flavor = "multi_thread", worker_threads = 1)]
async fn the_tracker_follows_the_plant_the_emulated_board_drives() {
    let text = quiet_truth_text();
    let options = EmulatorOptions {
        board: common::board_options(),
        link: None,
        pacing: Pacing::WallClock,
    };
    let emulator = Emulator::start(&options, None).unwrap();
    let streams = TrackerStreams {
        rate_hz: 50.0,
        ..TrackerStreams::new("127.0.0.1:0".parse().unwrap()).unwrap()
    };
    let tip = streams.tip_device.clone();
    let probe = emulator.plant_probe();
    let server = TrackerServer::start(tracker(&text), probe.clone(), streams).unwrap();
    let client = client(server.local_addr(), &[&tip]);
    let mut board = Client::new(PtyTransport::open(emulator.link_path()));
    board.handshake(&options.board.plant);
    for configuration in &CONFIGURATIONS_MM[1..3] {
        drive_until_settled(&mut board, &targets_um(configuration), 25.0);
        // The rods stand still once settled: a sample after this one shows where they are.
        let settled = probe.sample();
        let after = settled.time_s + 0.1;
        let mut streamed = None;
        assert!(
            eventually(|| {
                if let StreamState::Fresh {
                    pose, device_time, ..
                } = client.stream(&tip)
                {
                    streamed = (device_time.as_secs_f64() > after).then_some(pose);
                }
                streamed.is_some()
            })
            .await
        );
        let now = probe.sample();
        assert_eq!(
            now.positions_m, settled.positions_m,
            "the plant moved while settled"
        );
        let legs = &settled.positions_m[..6];
        for (got, target) in legs.iter().zip(configuration) {
            assert!(
                (got * 1e3 - target).abs() < 0.1,
                "{legs:?} for {configuration:?}"
            );
        }
        let (_, want) = expected_markers(&text, legs);
        let (distance, angle) = apart(&streamed.unwrap(), &want);
        assert!(
            distance < 1e-6 && angle < 1e-6,
            "{configuration:?}: {distance} m, {angle} rad"
        );
    }
    let counts = server.stop().unwrap();
    assert_eq!(counts.unsolved, 0, "{counts:?}");
    emulator.stop().unwrap();
}
