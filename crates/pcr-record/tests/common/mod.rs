//! A scripted session recorded with every channel, shared by the integration tests.

#![allow(clippy::unwrap_used, clippy::expect_used)] // helpers of tests
#![allow(dead_code)] // each test binary uses its own part

pub mod live;

use std::path::{Path, PathBuf};
use std::time::Duration;

use pcr_record::messages::*;
use pcr_record::scene::{RobotView, Rod, SceneStyle};
use pcr_record::{RecordStats, Recorder, RecorderConfig};

/// Tick period at 25 Hz, ns.
pub const TICK_NS: u64 = 40_000_000;

/// A fresh path in a fresh temporary directory (kept alive by the returned guard).
pub fn temp_path(name: &str) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join(name);
    (dir, path)
}

fn stamp(tick: u64) -> Stamp {
    Stamp {
        tick,
        t_ns: tick * TICK_NS,
    }
}

/// Deterministic values for tick `tick`, per leg.
fn legs(tick: u64, scale: f64) -> [f64; LEGS] {
    std::array::from_fn(|i| scale * ((tick as f64) * 0.05 + i as f64).sin())
}

/// The leg setpoints recorded on tick `tick`.
pub fn leg_setpoints(tick: u64) -> [f64; LEGS] {
    legs(tick, 0.002)
}

/// Every message of tick `tick`, as the daemon would record them.
pub fn record_tick(rec: &Recorder, tick: u64) {
    let stamp = stamp(tick);
    let engaged = tick % 50 >= 5;
    rec.record(&StateMsg {
        stamp,
        state: if engaged {
            StateKind::Engaged
        } else {
            StateKind::Idle
        },
        fault: None,
        link: LinkState::Up,
    });
    rec.record(&CommandMsg {
        zero_forces: false,
        toggle_stiffness: false,
        stamp,
        enabled: engaged,
        motion: MotionCommand::Velocity {
            linear_m_s: [0.001, 0.0, 0.0],
            angular_rad_s: [0.0, 0.0, 0.1],
        },
        jaws: [JawCommandMsg::Hold, JawCommandMsg::AngleRad(0.5)],
        clear_fault: false,
        go_home: false,
    });
    let pose = PoseMsg {
        position_m: [0.0005 * (tick as f64 * 0.1).sin(), 0.0, 0.042],
        orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
    };
    rec.record(&TargetMsg { stamp, pose });
    let solution = IkSolution {
        status: SolveStatus::Converged,
        q_m: legs(tick, 0.002),
        tau_n: legs(tick, 1.5),
        strain: legs(tick, 0.01).map(f64::abs),
        iterations: 3,
        model_error_m: None,
        model_error_rad: None,
    };
    rec.record(&IkMsg {
        stamp,
        full: solution,
        accepted: Some(AcceptedSolution {
            fraction: 1.0,
            slid_axes: 0,
            solution,
        }),
        solves: 1,
        solve_time_s: 0.0004,
        stale_dropped: 0,
    });
    if tick == 7 {
        // A failed solve: serde_json writes its NaNs as null.
        rec.record(&IkMsg {
            stamp,
            full: IkSolution {
                status: SolveStatus::Failed,
                q_m: [f64::NAN; LEGS],
                tau_n: [f64::NAN; LEGS],
                strain: [f64::INFINITY; LEGS],
                iterations: 30,
                model_error_m: None,
                model_error_rad: None,
            },
            accepted: None,
            solves: 1,
            solve_time_s: 0.002,
            stale_dropped: 2,
        });
    }
    if tick % 10 == 3 {
        rec.record(&GateMsg {
            stamp,
            decision: GateDecision::StepRejected {
                reason: Rejection::StrainLimit {
                    tube: 2,
                    strain: 0.026,
                },
            },
        });
    }
    rec.record(&GateMsg {
        stamp,
        decision: GateDecision::StepAccepted {
            fraction: 1.0,
            slid_axes: 0,
            solves: 1,
        },
    });
    rec.record(&SetpointsMsg {
        stamp,
        seq: tick,
        legs_m: solution.q_m,
        cables_m: [0.001, -0.001, 0.002, -0.002],
        jaw_rad: [0.3, 0.5],
    });
    rec.record(&TelemetryMsg {
        stamp,
        received_ns: stamp.t_ns.saturating_sub(1_000_000),
        legs_m: legs(tick.saturating_sub(1), 0.002),
        cables_m: [0.001, -0.001, 0.002, -0.002],
        fault_flags: 0,
    });
    if tick == 42 {
        rec.record(&FaultMsg {
            stamp,
            action: FaultAction::Latched,
            fault: Fault::TrackingError {
                actuator: ActuatorRef::Leg(3),
                error_m: 0.0012,
            },
        });
        rec.record(&InputMsg {
            stamp,
            source: "gamepad".into(),
            event: InputEvent::GamepadButton {
                button: "South".into(),
                pressed: true,
            },
        });
    }
    rec.record(&tracker_msg(stamp));
    let view = RobotView {
        force: None,
        stamp,
        ee_pose: pose,
        rods: (0..LEGS)
            .map(|leg| Rod {
                points_m: (0..20)
                    .map(|k| {
                        [
                            0.01 * (leg as f64).cos(),
                            0.01 * (leg as f64).sin(),
                            0.002 * k as f64,
                        ]
                    })
                    .collect(),
                strain: solution.strain[leg],
            })
            .collect(),
        jaw_rad: [0.3, 0.5],
        strain_limit: 0.025,
        style: SceneStyle::default(),
    };
    rec.record(&view.transforms());
    rec.record(&view.scene());
}

/// The tracker on tick `tick`: the base fresh, then stale; the tip never seen, then
/// lost (every state of a stream appears in a recording of 50 ticks or more).
fn tracker_msg(stamp: Stamp) -> TrackerMsg {
    let device_time_ns = 1_766_000_000_250_000_000 + stamp.tick * 16_666_667;
    let base = match stamp.tick % 50 < 25 {
        true => TrackerStreamState::Fresh {
            pose: PoseMsg {
                position_m: [0.1, -0.05, 1.2],
                orientation_xyzw: [0.0, 0.0, 0.149, 0.989],
            },
            device_time_ns,
            age_ns: 3_000_000,
        },
        false => TrackerStreamState::Stale {
            device_time_ns,
            age_ns: 120_000_000,
        },
    };
    let tip = match stamp.tick % 50 < 40 {
        true => TrackerStreamState::NeverSeen,
        false => TrackerStreamState::Lost {
            why: "server closed the connection".into(),
            down_for_ns: 40_000_000,
        },
    };
    TrackerMsg {
        stamp,
        server: "127.0.0.1:18944".into(),
        base: TrackerStream {
            device: "BaseToTracker".into(),
            state: base,
        },
        tip: TrackerStream {
            device: "TipToTracker".into(),
            state: tip,
        },
    }
}

/// Records `ticks` ticks to `path`, pausing `pause` after each so the writer
/// finishes several chunks (flush interval `flush`).
pub fn record_session(path: &Path, ticks: u64, pause: Duration, flush: Duration) -> RecordStats {
    let rec = Recorder::start(RecorderConfig {
        path: Some(path.to_path_buf()),
        flush_interval: flush,
        session: [("config".to_string(), "config/gripper-pcr.toml".to_string())].into(),
        ..RecorderConfig::default()
    })
    .expect("recorder starts");
    for tick in 0..ticks {
        record_tick(&rec, tick);
        std::thread::sleep(pause);
    }
    rec.finish().expect("recording finishes")
}
