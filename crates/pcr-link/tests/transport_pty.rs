//! The serial transport over a pseudo-terminal pair against an in-process fake board.
#![allow(clippy::expect_used, clippy::unwrap_used)] // test fixtures

use std::io::{Read, Write};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use pcr_link::codec::{encode, Decoder, Frame};
use pcr_link::message::*;
use pcr_link::transport::{BoardLink, LinkError, LinkSettings};
use serialport::{SerialPort, TTYPort};

/// How the fake board behaves.
#[derive(Clone, Copy)]
struct Behaviour {
    /// Like a Mega after DTR: bootloader noise, then an unsolicited READY after this delay.
    ready_after_open: Option<Duration>,
    /// Answer HELLO with READY.
    answer_hello: bool,
}

fn ready(session_id: u32) -> Message {
    Message::Ready(Ready {
        firmware_major: 0,
        firmware_minor: 2,
        firmware_patch: 0,
        protocol_version: 2,
        actuator_count: 10,
        reset_cause: 0x02,
        config_source: ConfigSource::Defaults,
        state: BoardState::Idle,
        session_id,
    })
}

fn telemetry_for(seq: u16, targets: &[i32], session_id: u32) -> Message {
    Message::Telemetry(Telemetry {
        setpoint_seq: seq,
        board_time_ms: 1234,
        state: BoardState::Running,
        faults: Faults::default(),
        loop_overruns: 0,
        loop_us_max: 1800,
        rx_dropped: 0,
        settled_mask: 0x3FF,
        limit_mask: 0,
        tracking_mask: 0,
        stall_mask: 0,
        actuators: targets
            .iter()
            .map(|&t| ActuatorTelemetry {
                position_um: t,
                output: 0,
            })
            .collect(),
        force_mn: vec![],
        session_id,
    })
}

/// The board side of the pty: answers like the firmware would, until stopped.
struct FakeBoard {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    path: String,
    _slave: TTYPort,
}

impl FakeBoard {
    fn start(behaviour: Behaviour) -> FakeBoard {
        let (mut master, slave) = TTYPort::pair().expect("pty pair");
        let path = slave.name().expect("pty path");
        master.set_timeout(Duration::from_millis(5)).unwrap();
        let stop = Arc::new(AtomicBool::new(false));
        let stop_flag = stop.clone();
        let thread = std::thread::spawn(move || {
            let start = Instant::now();
            let mut seq = 0u16;
            let mut reply = |master: &mut TTYPort, m: &Message| {
                let _ = master.write_all(&encode(seq, m).unwrap());
                seq = seq.wrapping_add(1);
            };
            let mut decoder = Decoder::new();
            let mut announced = false;
            let mut session_id = 0;
            let _ = master.write_all(&[0x1B, 0x55, 0xF0, 0x00, 0x42]); // bootloader noise
            let mut buf = [0u8; 256];
            while !stop_flag.load(Ordering::Relaxed) {
                if let Some(delay) = behaviour.ready_after_open {
                    if !announced && start.elapsed() >= delay {
                        let _ = master.write_all(&[0]); // like the firmware: end the noise first
                        reply(&mut master, &ready(0));
                        announced = true;
                    }
                }
                let n = master.read(&mut buf).unwrap_or(0);
                let frames: Vec<Frame> = decoder.feed(&buf[..n]).filter_map(Result::ok).collect();
                for frame in frames {
                    match frame.message {
                        Message::Hello(h) if behaviour.answer_hello => {
                            session_id = h.session_id;
                            reply(&mut master, &ready(h.session_id))
                        }
                        Message::ConfigBoard(_) => reply(
                            &mut master,
                            &Message::Ack(Ack {
                                acked_type: msg_type::CONFIG_BOARD,
                                acked_seq: frame.seq,
                            }),
                        ),
                        Message::ConfigActuator(_) => {
                            // Telemetry first, so the client must keep it while waiting for its answer.
                            reply(&mut master, &telemetry_for(0, &[0; 10], session_id));
                            reply(
                                &mut master,
                                &Message::Error(ErrorReply {
                                    rejected_type: msg_type::CONFIG_ACTUATOR,
                                    rejected_seq: frame.seq,
                                    code: ErrorCode::BadValue,
                                }),
                            );
                        }
                        Message::Setpoints(sp) => reply(
                            &mut master,
                            &telemetry_for(frame.seq, &sp.target_um, session_id),
                        ),
                        _ => {}
                    }
                }
            }
        });
        FakeBoard {
            stop,
            thread: Some(thread),
            path,
            _slave: slave,
        }
    }
}

impl Drop for FakeBoard {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn fast_settings() -> LinkSettings {
    LinkSettings {
        baud_rate: 115_200,
        reset_grace: Duration::from_millis(100),
        hello_interval: Duration::from_millis(100),
        ready_timeout: Duration::from_secs(3),
        ..LinkSettings::default()
    }
}

#[test]
fn the_boot_ready_of_a_resetting_board_ends_the_grace_and_hello_starts_our_session() {
    let board = FakeBoard::start(Behaviour {
        ready_after_open: Some(Duration::from_millis(300)),
        answer_hello: true,
    });
    let settings = LinkSettings {
        reset_grace: Duration::from_secs(2),
        ..fast_settings()
    };
    let started = Instant::now();
    let (link, ready) = BoardLink::open(&board.path, &settings).expect("handshake");
    assert!(
        started.elapsed() < Duration::from_secs(1),
        "HELLO right after the boot READY"
    );
    assert_eq!(ready.actuator_count, 10);
    assert_ne!(link.session_id(), 0);
    assert_eq!(ready.session_id, link.session_id());
}

#[test]
fn a_boot_ready_alone_is_no_session() {
    let board = FakeBoard::start(Behaviour {
        ready_after_open: Some(Duration::from_millis(50)),
        answer_hello: false,
    });
    let settings = LinkSettings {
        ready_timeout: Duration::from_millis(600),
        ..fast_settings()
    };
    assert!(matches!(
        BoardLink::open(&board.path, &settings),
        Err(LinkError::ReadyTimeout(_))
    ));
}

#[test]
fn open_says_hello_to_a_board_that_did_not_reset() {
    let board = FakeBoard::start(Behaviour {
        ready_after_open: None,
        answer_hello: true,
    });
    let started = Instant::now();
    let (link, ready) = BoardLink::open(&board.path, &fast_settings()).expect("handshake");
    assert_eq!(ready.protocol_version, 2);
    assert_eq!(ready.session_id, link.session_id());
    assert!(
        started.elapsed() >= Duration::from_millis(100),
        "HELLO only after the reset grace"
    );
}

#[test]
fn open_gives_up_when_no_ready_comes() {
    let board = FakeBoard::start(Behaviour {
        ready_after_open: None,
        answer_hello: false,
    });
    let settings = LinkSettings {
        ready_timeout: Duration::from_millis(400),
        ..fast_settings()
    };
    match BoardLink::open(&board.path, &settings) {
        Err(LinkError::ReadyTimeout(waited)) => assert_eq!(waited, Duration::from_millis(400)),
        other => panic!("expected a READY timeout, got {other:?}"),
    }
}

#[test]
fn opening_a_missing_device_is_an_error_value() {
    let err = BoardLink::open("/dev/does-not-exist-pcr", &fast_settings()).unwrap_err();
    assert!(matches!(err, LinkError::Open { .. }), "{err:?}");
}

#[test]
fn setpoints_come_back_as_telemetry_echoing_their_seq() {
    let board = FakeBoard::start(Behaviour {
        ready_after_open: None,
        answer_hello: true,
    });
    let (mut link, _) = BoardLink::open(&board.path, &fast_settings()).expect("handshake");
    let noise_drops = link.drops().total(); // the bootloader noise before the handshake
    for round in 0..25 {
        let targets: Vec<i32> = (0..10).map(|i| 1000 * i + round).collect();
        let seq = link
            .send(&Message::Setpoints(Setpoints {
                target_um: targets.clone(),
            }))
            .unwrap();
        let frame = link
            .recv(Duration::from_secs(1))
            .unwrap()
            .expect("telemetry");
        let Message::Telemetry(t) = frame.message else {
            panic!("expected telemetry, got {frame:?}")
        };
        assert_eq!(t.setpoint_seq, seq);
        let positions: Vec<i32> = t.actuators.iter().map(|a| a.position_um).collect();
        assert_eq!(positions, targets);
    }
    assert_eq!(link.drops().total(), noise_drops);
}

#[test]
fn commands_wait_for_their_own_ack_or_error_and_keep_other_frames() {
    let board = FakeBoard::start(Behaviour {
        ready_after_open: None,
        answer_hello: true,
    });
    let (mut link, _) = BoardLink::open(&board.path, &fast_settings()).expect("handshake");
    let board_config = BoardConfig {
        watchdog_ms: 200,
        loop_rate_hz: 250,
        idle_telemetry_ms: 100,
    };
    link.command(&Message::ConfigBoard(board_config), Duration::from_secs(1))
        .expect("acked");
    let actuator = ActuatorConfig {
        index: 0,
        flags: ActuatorConfig::FLAG_ENABLED,
        adc_a: 0,
        um_a: 0,
        adc_b: 1023,
        um_b: 10_000,
        stroke_min_um: 0,
        stroke_max_um: 10_000,
        kp_per_mm: 1.0,
        ki_per_mm_s: 0.5,
        integral_limit: 0.25,
        max_duty: 4095,
        min_duty: 800,
        deadband_um: 30,
        tracking_limit_um: 2000,
        tracking_time_ms: 3000,
        stall_duty: 2000,
        stall_um: 50,
        stall_time_ms: 500,
        adc_channel: 0,
        motor: 0,
        pot_margin_counts: 0,
        max_step_um: 1500,
    };
    match link.configure(board_config, &[actuator], &[], Duration::from_secs(1)) {
        Err(LinkError::Refused {
            code: ErrorCode::BadValue,
            ..
        }) => {}
        other => panic!("expected a refusal, got {other:?}"),
    }
    let kept = link
        .recv(Duration::from_millis(10))
        .unwrap()
        .expect("the telemetry sent before the ERROR");
    assert!(matches!(kept.message, Message::Telemetry(_)));
}

#[test]
fn an_unplugged_board_is_an_io_error_not_a_hang() {
    let board = FakeBoard::start(Behaviour {
        ready_after_open: None,
        answer_hello: true,
    });
    let (mut link, _) = BoardLink::open(&board.path, &fast_settings()).expect("handshake");
    drop(board); // closes the pty master, like pulling the USB cable
    let started = Instant::now();
    let outcome = loop {
        match link.recv(Duration::from_millis(50)) {
            Err(e) => break Ok(e),
            Ok(_) if started.elapsed() > Duration::from_secs(2) => {
                break Err("still no error after 2 s")
            }
            Ok(_) => {}
        }
    };
    assert!(matches!(outcome, Ok(LinkError::Io(_))), "{outcome:?}");
}
