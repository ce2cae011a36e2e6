//! `pcr emulate`: the emulated actuator board on a pseudo-terminal, for `pcrd`, the test
//! clients and anyone without the hardware. The firmware's own C++ logic runs natively
//! against simulated L12 actuators (or, with `--simavr`, the real Mega ELF runs in
//! simavr); the first line of stdout is `link: <pty path>`, with `--tracker` the second
//! `tracker: <address>` (the emulated tracker, docs/tracker.md). It runs until SIGTERM,
//! SIGINT or SIGHUP, then stops the board (and the simavr host), removes its `--link`
//! and exits 0 with one closing line on stderr; a board that stops by itself exits 1.

use std::io::Write;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::time::Duration;

use nalgebra::Vector6;
use pcr_board::{
    BoardOptions, EmulatedTracker, Emulator, EmulatorOptions, FaultOptions, ImperfectLoadCells,
    KinetostaticLoadCells, LineFaults, LoadCells, Pacing, PlantConfig, RunReport, ScheduledWrench,
    SensorErrors, SimavrBoard, SimavrOptions, SlowActuator, TrackerCounts, TrackerServer,
    TrackerStreams, TrueRobot, DEFAULT_BASE_DEVICE, DEFAULT_RATE_HZ, DEFAULT_TIP_DEVICE,
};
use pcr_config::tracker::{SHIPPED_TRACKER_TRUTH, SHIPPED_TRACKER_TRUTH_NAME};
use pcr_config::TrackerTruth;
use pcr_igtl::DeviceName;
use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
use signal_hook::iterator::Signals;

use crate::{CliError, Outcome};

/// Arguments of `pcr emulate`.
#[derive(Debug, clap::Args)]
#[command(group = clap::ArgGroup::new("load_cells").multiple(true).args(["tip_wrench", "tip_wrench_at"]))]
pub struct EmulateArgs {
    /// Robot (and session) configuration: the jaws are wired as its `[teleop.gripper]`
    /// says, the load cells use its robot, the line rate is its `[link] baud`.
    #[arg(long)]
    pub config: PathBuf,
    /// Also make this symlink point at the pty (a fixed path to open).
    #[arg(long)]
    pub link: Option<PathBuf>,
    /// Run the real firmware ELF in simavr instead of the native core (needs
    /// `make -C firmware`). The simavr host injects no faults: the fault flags and
    /// `--tip-wrench` are refused with it.
    #[arg(long)]
    pub simavr: bool,
    /// Where `make -C firmware` put the ELF and the simavr host.
    #[arg(long, default_value = "firmware")]
    pub firmware_dir: PathBuf,
    /// Load cells on the legs reading the forces of this tip wrench `Fx,Fy,Fz,Mx,My,Mz`
    /// (N, N*m, global frame), computed with the kinetostatics model.
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        num_args = 1,
        conflicts_with = "simavr"
    )]
    pub tip_wrench: Option<Vec<f64>>,
    /// Load cells as `--tip-wrench` (zero wrench when it is not given) whose wrench
    /// becomes `Fx,Fy,Fz,Mx,My,Mz` from board time `S` seconds: a weight hung or taken
    /// off mid-session, `S:Fx,Fy,Fz,Mx,My,Mz` (repeatable).
    #[arg(long = "tip-wrench-at", value_name = "S:WRENCH", value_parser = parse_timed_wrench, allow_hyphen_values = true, conflicts_with = "simavr")]
    pub tip_wrench_at: Vec<TimedWrench>,
    /// With load cells: their white noise, its 95 % range (3 standard
    /// deviations), N.
    #[arg(long, default_value_t = SensorErrors::SEED.noise_n, requires = "load_cells")]
    pub load_cell_noise_n: f64,
    /// With load cells: their repeatability, the mean deviation of a
    /// configuration's reading when it is revisited, N (the seed's 0.15 N).
    #[arg(long, default_value_t = SensorErrors::SEED.repeatability_n, requires = "load_cells")]
    pub load_cell_repeatability_n: f64,
    /// With load cells: each one's zero drifts at a rate drawn within this, N/min.
    #[arg(long, default_value_t = SensorErrors::SEED.drift_n_per_min, requires = "load_cells")]
    pub load_cell_drift_n_per_min: f64,
    /// Probability (0..=1) that a byte is dropped, in each direction.
    #[arg(long, default_value_t = 0.0, value_parser = parse_rate, allow_hyphen_values = true, conflicts_with = "simavr")]
    pub drop_rate: f64,
    /// Probability (0..=1) that a byte has bits flipped, in each direction.
    #[arg(long, default_value_t = 0.0, value_parser = parse_rate, allow_hyphen_values = true, conflicts_with = "simavr")]
    pub corrupt_rate: f64,
    /// Probability (0..=1) that the line stalls before a byte, in each direction; later
    /// bytes wait behind it (order is kept).
    #[arg(long, default_value_t = 0.0, value_parser = parse_rate, allow_hyphen_values = true, conflicts_with = "simavr")]
    pub delay_rate: f64,
    /// Length of one stall, ms (finite, >= 0). A rate times this above the time of a
    /// byte on the line (87 us at 115200 baud) makes the line fall ever further behind.
    #[arg(long, default_value_t = 0.0, value_parser = parse_delay_ms, allow_hyphen_values = true, conflicts_with = "simavr")]
    pub delay_ms: f64,
    /// Seed of the byte faults (a failing run replays exactly).
    #[arg(long, default_value_t = 0)]
    pub fault_seed: u64,
    /// Jam actuator I from the start (repeatable).
    #[arg(long = "stuck", value_name = "I", conflicts_with = "simavr")]
    pub stuck: Vec<usize>,
    /// Slow actuator I to a fraction of its speed, `I:SCALE` (repeatable).
    #[arg(long = "slow", value_name = "I:SCALE", value_parser = parse_slow, conflicts_with = "simavr")]
    pub slow: Vec<SlowActuator>,
    /// Mount actuator I's pot off its model's span: `I:LOW_MV:HIGH_MV`, its wiper voltage
    /// at the retracted end stop and at full stroke (repeatable; what `pcr calibrate pots`
    /// measures). Works with `--simavr` too.
    #[arg(long = "pot-span", value_name = "I:LOW_MV:HIGH_MV", value_parser = parse_pot_span)]
    pub pot_span: Vec<PotSpan>,
    /// Wire actuators I and J's motors to each other's shield terminals, `I,J`
    /// (repeatable): a miswired plant for `pcr board check-wiring`. Works with `--simavr`.
    #[arg(long = "swap-motors", value_name = "I,J", value_parser = parse_pair)]
    pub swap_motors: Vec<(usize, usize)>,
    /// Cross actuator I's motor leads, so its rod runs against the duty (repeatable).
    /// Works with `--simavr`.
    #[arg(long = "reverse-motor", value_name = "I")]
    pub reverse_motor: Vec<usize>,
    /// Board time (s) at which the board resets itself.
    #[arg(long, conflicts_with = "simavr")]
    pub reset_at_s: Option<f64>,
    /// Board time (s) at which the pty is closed (unplug).
    #[arg(long, conflicts_with = "simavr")]
    pub unplug_at_s: Option<f64>,
    /// Board time (s) from which no telemetry is sent.
    #[arg(long, conflicts_with = "simavr")]
    pub mute_telemetry_at_s: Option<f64>,
    /// Run the emulated tracker: an OpenIGTLink server on this loopback address (port 0
    /// picks a free one; stdout's second line is `tracker: ADDR`) streaming the base and
    /// tip marker poses of a true robot perturbed from the model (docs/tracker.md). Not
    /// with `--simavr`: the plant's positions are then in the simavr host process.
    #[arg(long, value_name = "ADDR", conflicts_with = "simavr")]
    pub tracker: Option<SocketAddr>,
    /// With `--tracker`: the truth file (perturbations, markers, noise); default the
    /// shipped `config/tracker-truth.toml`.
    #[arg(long, value_name = "FILE", requires = "tracker")]
    pub tracker_truth: Option<PathBuf>,
    /// With `--tracker`: measurements per second.
    #[arg(long, default_value_t = DEFAULT_RATE_HZ, requires = "tracker")]
    pub tracker_rate_hz: f64,
    /// With `--tracker`: device name of the base marker's stream.
    #[arg(long, default_value = DEFAULT_BASE_DEVICE, value_parser = parse_device, requires = "tracker")]
    pub tracker_base_device: DeviceName,
    /// With `--tracker`: device name of the tip marker's stream.
    #[arg(long, default_value = DEFAULT_TIP_DEVICE, value_parser = parse_device, requires = "tracker")]
    pub tracker_tip_device: DeviceName,
    /// With `--tracker`: board time (s) from which both markers are out of view (nothing
    /// is streamed, the connection stays: clients see the streams go stale).
    #[arg(long, value_name = "S", requires = "tracker")]
    pub tracker_occlude_at_s: Option<f64>,
}

/// An OpenIGTLink device name: at most 20 printable ASCII characters.
fn parse_device(text: &str) -> Result<DeviceName, String> {
    DeviceName::new(text).map_err(|e| e.to_string())
}

/// A probability: a finite number in 0..=1.
fn parse_rate(text: &str) -> Result<f64, String> {
    let rate: f64 = text.trim().parse().map_err(|e| format!("{e}"))?;
    match (0.0..=1.0).contains(&rate) {
        true => Ok(rate),
        false => Err(format!("{rate} is not a probability in 0..=1")),
    }
}

/// A stall length: a finite number of milliseconds, not negative.
fn parse_delay_ms(text: &str) -> Result<f64, String> {
    let ms: f64 = text.trim().parse().map_err(|e| format!("{e}"))?;
    match ms.is_finite() && ms >= 0.0 {
        true => Ok(ms),
        false => Err(format!("{ms} is not a finite number of ms >= 0")),
    }
}

fn parse_slow(text: &str) -> Result<SlowActuator, String> {
    let (index, scale) = text.split_once(':').ok_or("expected I:SCALE, e.g. 3:0.5")?;
    Ok(SlowActuator {
        index: index
            .trim()
            .parse()
            .map_err(|e| format!("actuator index: {e}"))?,
        speed_scale: scale
            .trim()
            .parse()
            .map_err(|e| format!("speed scale: {e}"))?,
    })
}

/// A change of the tip wrench at a board time (`--tip-wrench-at`).
#[derive(Debug, Clone, Copy)]
pub struct TimedWrench {
    /// Board time of the change, s.
    at_s: f64,
    /// The wrench from then on, N and N m (global frame).
    wrench: Vector6<f64>,
}

fn parse_timed_wrench(text: &str) -> Result<TimedWrench, String> {
    let (at, wrench) = text
        .split_once(':')
        .ok_or("expected S:Fx,Fy,Fz,Mx,My,Mz, e.g. 5:0,0,-2.94,0,0,0")?;
    let at_s: f64 = at.trim().parse().map_err(|e| format!("time: {e}"))?;
    if !(at_s.is_finite() && at_s >= 0.0) {
        return Err(format!(
            "time {at_s}: expected a finite number of seconds >= 0"
        ));
    }
    let values = wrench
        .split(',')
        .map(|v| {
            v.trim()
                .parse::<f64>()
                .map_err(|e| format!("wrench `{v}`: {e}"))
        })
        .collect::<Result<Vec<_>, _>>()?;
    let values: [f64; 6] = values
        .try_into()
        .map_err(|v: Vec<f64>| format!("wrench: expected 6 numbers, got {}", v.len()))?;
    match values.iter().all(|v| v.is_finite()) {
        true => Ok(TimedWrench {
            at_s,
            wrench: Vector6::from(values),
        }),
        false => Err("wrench: every number must be finite".into()),
    }
}

/// A pot mounted off its model's span (`--pot-span`).
#[derive(Debug, Clone, Copy)]
pub struct PotSpan {
    /// The actuator.
    index: usize,
    /// Wiper voltage at the retracted end stop, mV.
    low_mv: f64,
    /// Wiper voltage at full stroke, mV.
    high_mv: f64,
}

fn parse_pot_span(text: &str) -> Result<PotSpan, String> {
    let parts: Vec<&str> = text.split(':').map(str::trim).collect();
    let [index, low, high] = parts.as_slice() else {
        return Err("expected I:LOW_MV:HIGH_MV, e.g. 1:300:4700".into());
    };
    let millivolts = |v: &str| -> Result<f64, String> {
        let mv: f64 = v.parse().map_err(|e| format!("wiper voltage: {e}"))?;
        match mv.is_finite() {
            true => Ok(mv),
            false => Err(format!("{mv} is not a wiper voltage in mV")),
        }
    };
    Ok(PotSpan {
        index: index.parse().map_err(|e| format!("actuator index: {e}"))?,
        low_mv: millivolts(low)?,
        high_mv: millivolts(high)?,
    })
}

/// `plant` wired as the flags fake it: the pots of `--pot-span` mounted off their models'
/// spans, the motors of `--swap-motors` on each other's terminals, the motors of
/// `--reverse-motor` with their leads crossed. An actuator the plant does not have, or a
/// pair that is one actuator, is bad usage (the plant's own check judges the voltages).
fn miswired_plant(mut plant: PlantConfig, args: &EmulateArgs) -> Result<PlantConfig, CliError> {
    for span in &args.pot_span {
        let wiring = actuator_mut(&mut plant, "--pot-span", span.index)?;
        wiring.pot_low_mv = Some(span.low_mv);
        wiring.pot_high_mv = Some(span.high_mv);
    }
    for &(a, b) in &args.swap_motors {
        if a == b {
            return Err(usage(format!(
                "--swap-motors {a},{b}: two different actuators"
            )));
        }
        let mut terminals =
            |i| actuator_mut(&mut plant, "--swap-motors", i).map(|w| (w.shield, w.motor));
        let (of_a, of_b) = (terminals(a)?, terminals(b)?);
        for (i, (shield, motor)) in [(a, of_b), (b, of_a)] {
            let wiring = actuator_mut(&mut plant, "--swap-motors", i)?;
            (wiring.shield, wiring.motor) = (shield, motor);
        }
    }
    for &index in &args.reverse_motor {
        let wiring = actuator_mut(&mut plant, "--reverse-motor", index)?;
        wiring.motor_reversed = !wiring.motor_reversed;
    }
    plant.to_params().map_err(usage)?;
    Ok(plant)
}

/// The wiring of `plant`'s actuator `index`, or bad usage of `flag` naming the range.
fn actuator_mut<'a>(
    plant: &'a mut PlantConfig,
    flag: &str,
    index: usize,
) -> Result<&'a mut pcr_board::ActuatorWiring, CliError> {
    let count = plant.actuators.len();
    plant.actuators.get_mut(index).ok_or_else(|| {
        usage(format!(
            "{flag} {index}: the plant has actuators 0-{}",
            count.saturating_sub(1)
        ))
    })
}

/// `I,J`: two actuator indices.
fn parse_pair(text: &str) -> Result<(usize, usize), String> {
    let index = |v: &str| {
        v.trim()
            .parse::<usize>()
            .map_err(|e| format!("actuator index {v:?}: {e}"))
    };
    match text.split(',').collect::<Vec<_>>().as_slice() {
        [a, b] => Ok((index(a)?, index(b)?)),
        _ => Err("expected I,J, e.g. 1,2".into()),
    }
}

/// Time between load-cell readings, s.
const LOAD_CELL_PERIOD_S: f64 = 0.01;

/// Signals that stop `pcr emulate` cleanly (what a shell, a CI runner or a test
/// harness sends).
const STOP_SIGNALS: [i32; 3] = [SIGTERM, SIGINT, SIGHUP];
/// How often the board and the signals are looked at while the emulator runs.
const WATCH_PERIOD: Duration = Duration::from_millis(20);

/// Runs `pcr emulate` until a stop signal (exit 0) or until the board stops by
/// itself (exit 1).
pub fn run_emulator(args: &EmulateArgs) -> Result<Outcome, CliError> {
    // Before any pty or child exists: from here on a stop signal is a clean stop.
    let mut signals = Signals::new(STOP_SIGNALS)
        .map_err(|e| CliError::Usage(format!("cannot watch for stop signals: {e}")))?;
    let config = pcr_config::load(&args.config)?;
    let plant = miswired_plant(plant_of(&config)?, args)?;
    match args.simavr {
        true => serve_simavr(args, plant, &mut signals),
        false => serve_native(args, &config, plant, &mut signals),
    }
}

/// The first line of stdout, the contract with scripts: flushed before anything else.
fn announce(link: &Path) {
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "link: {}", link.display()).and_then(|()| out.flush());
}

/// The native core until a stop signal; the closing line counts what the faults did.
fn serve_native(
    args: &EmulateArgs,
    config: &pcr_config::Config,
    plant: PlantConfig,
    signals: &mut Signals,
) -> Result<Outcome, CliError> {
    let options = EmulatorOptions {
        board: BoardOptions {
            plant,
            baud: config.session.as_ref().map_or(115_200, |s| s.link.baud),
            faults: faults_of(args),
            load_cell_period_s: LOAD_CELL_PERIOD_S,
        },
        link: args.link.clone(),
        pacing: Pacing::WallClock,
    };
    let load_cells = load_cells_of(args, config)?;
    let tracker = tracker_of(args, config)?;
    let emulator = Emulator::start(&options, load_cells).map_err(usage)?;
    let tracker = tracker
        .map(|(tracker, streams)| TrackerServer::start(tracker, emulator.plant_probe(), streams))
        .transpose()
        .map_err(usage)?;
    announce(emulator.link_path());
    if let Some(tracker) = &tracker {
        announce_tracker(tracker.local_addr());
    }
    let stopped_by = watch(signals, || Ok(emulator.has_stopped()))?;
    let tracker_counts = tracker
        .map(TrackerServer::stop)
        .transpose()
        .map_err(usage)?;
    let counts = tracker_counts
        .as_ref()
        .map_or(String::new(), tracker_summary);
    let Some(signal) = stopped_by else {
        match emulator.wait() {
            Ok(report) => eprintln!(
                "pcr emulate: the board stopped; {}{counts}",
                summary(&report)
            ),
            Err(e) => eprintln!("pcr emulate: the board stopped: {e}{counts}"),
        }
        return Ok(Outcome::Unsuccessful);
    };
    let report = emulator.stop().map_err(usage)?;
    eprintln!(
        "pcr emulate: {signal}: stopped; {}{counts}",
        summary(&report)
    );
    Ok(Outcome::Success)
}

/// The second line of stdout with `--tracker`, after `link:`: where the tracker listens.
fn announce_tracker(address: SocketAddr) {
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "tracker: {address}").and_then(|()| out.flush());
}

/// The closing line's tracker counts.
fn tracker_summary(counts: &TrackerCounts) -> String {
    format!(
        "; tracker: {} measurement(s), {} streamed, {} not solved, {} occluded, {} client(s) \
         (solves: {} warm, {} cold, {} warm failed)",
        counts.samples,
        counts.streamed,
        counts.unsolved,
        counts.occluded,
        counts.clients,
        counts.solves.warm,
        counts.solves.cold,
        counts.solves.warm_failed
    )
}

/// The emulated tracker `--tracker` asks for (None without it): the truth loaded for the
/// config's robot, the address checked to be loopback.
fn tracker_of(
    args: &EmulateArgs,
    config: &pcr_config::Config,
) -> Result<Option<(EmulatedTracker, TrackerStreams)>, CliError> {
    let Some(bind) = args.tracker else {
        return Ok(None);
    };
    if !bind.ip().is_loopback() {
        return Err(usage(format!(
            "--tracker {bind}: the emulated tracker listens on a loopback address only \
             (e.g. 127.0.0.1): its clients run on this machine"
        )));
    }
    let params = &config.robot.params;
    let truth = load_truth(args.tracker_truth.as_deref(), params.legs.len())?;
    let tip_wrench = tip_wrench_of(args, params)?.unwrap_or_else(Vector6::zeros);
    let robot = TrueRobot::new(params, &truth, &leg_home_m(config), tip_wrench).map_err(usage)?;
    let tracker = EmulatedTracker::new(robot, &truth);
    let streams = TrackerStreams {
        rate_hz: args.tracker_rate_hz,
        base_device: args.tracker_base_device.clone(),
        tip_device: args.tracker_tip_device.clone(),
        occluded_from_s: args.tracker_occlude_at_s,
        ..TrackerStreams::new(bind).map_err(usage)?
    };
    Ok(Some((tracker, streams)))
}

/// The truth file `path`, or the shipped one, for a robot of `legs` legs.
fn load_truth(path: Option<&Path>, legs: usize) -> Result<TrackerTruth, CliError> {
    let truth = match path {
        Some(path) => pcr_config::load_tracker_truth(path, legs)?,
        None => pcr_config::parse_tracker_truth(
            Path::new(SHIPPED_TRACKER_TRUTH_NAME),
            SHIPPED_TRACKER_TRUTH,
            legs,
        )?,
    };
    Ok(truth)
}

/// Each leg's actuator position at `q = 0`, m: the session's `[teleop.actuators]
/// leg_home_mm`, or for a robot-only file the robot's home in its stroke (pcr-config
/// checks that the two agree when both are given).
fn leg_home_m(config: &pcr_config::Config) -> Vec<f64> {
    let legs = &config.robot.params.legs;
    match &config.session {
        Some(session) => vec![session.teleop.actuators.leg_home_mm * 1e-3; legs.len()],
        None => legs.iter().map(|leg| -leg.stroke.min_m).collect(),
    }
}

/// The closing line's counts.
fn summary(report: &RunReport) -> String {
    format!(
        "{} connection(s); bytes to the board: {}; to the host: {}",
        report.connections, report.to_board, report.to_host
    )
}

/// The firmware ELF in simavr until a stop signal, then the host is stopped and reaped.
fn serve_simavr(
    args: &EmulateArgs,
    plant: PlantConfig,
    signals: &mut Signals,
) -> Result<Outcome, CliError> {
    let options = SimavrOptions::in_firmware_dir(&args.firmware_dir, plant, args.link.clone());
    let mut board = SimavrBoard::start(&options).map_err(usage)?;
    announce(board.link_path());
    let stopped_by = watch(signals, || Ok(board.has_exited().map_err(usage)?.is_some()))?;
    let status = board.stop().map_err(usage)?;
    match stopped_by {
        Some(signal) => {
            eprintln!("pcr emulate: {signal}: stopped the simavr host ({status})");
            Ok(Outcome::Success)
        }
        None => {
            eprintln!("pcr emulate: the simavr host stopped by itself ({status})");
            Ok(Outcome::Unsuccessful)
        }
    }
}

/// Blocks until a stop signal arrives (its name) or `ended` says the board has
/// stopped by itself (None).
fn watch(
    signals: &mut Signals,
    mut ended: impl FnMut() -> Result<bool, CliError>,
) -> Result<Option<&'static str>, CliError> {
    let name = |signal| signal_hook::low_level::signal_name(signal).unwrap_or("signal");
    loop {
        if let Some(signal) = signals.pending().next() {
            return Ok(Some(name(signal)));
        }
        if ended()? {
            // A Ctrl-C reaches the simavr host too: it may end just before our signal is seen.
            return Ok(signals.pending().next().map(name));
        }
        std::thread::sleep(WATCH_PERIOD);
    }
}

fn usage(error: impl std::fmt::Display) -> CliError {
    CliError::Usage(error.to_string())
}

/// The shipped L12 plant, with the jaws wired as the config's gripper when it has one.
fn plant_of(config: &pcr_config::Config) -> Result<PlantConfig, CliError> {
    let plant = match &config.session {
        Some(session) => pcr_board::emulate::plant_for(&session.teleop.gripper),
        None => PlantConfig::shipped().map_err(pcr_board::emulate::EmulateError::from),
    };
    plant.map_err(usage)
}

fn faults_of(args: &EmulateArgs) -> FaultOptions {
    let line = LineFaults {
        drop_rate: args.drop_rate,
        corrupt_rate: args.corrupt_rate,
        delay_rate: args.delay_rate,
        delay_ms: args.delay_ms,
    };
    FaultOptions {
        seed: args.fault_seed,
        to_board: line.clone(),
        to_host: line,
        stuck: args.stuck.clone(),
        slow: args.slow.clone(),
        reset_at_s: args.reset_at_s,
        unplug_at_s: args.unplug_at_s,
        mute_telemetry_at_s: args.mute_telemetry_at_s,
    }
}

/// `--tip-wrench` as a wrench, when given; it and every `--tip-wrench-at` wrench checked
/// against what the robot `params` describes can take at all (as `pcr solve --wrench`).
fn tip_wrench_of(
    args: &EmulateArgs,
    params: &pcr_model::RobotParams,
) -> Result<Option<Vector6<f64>>, CliError> {
    let domain = crate::limits::Domain::of(params);
    for change in &args.tip_wrench_at {
        domain.check_wrench(&change.wrench).map_err(|e| {
            CliError::Usage(format!("--tip-wrench-at {}: {}", change.at_s, e.message))
        })?;
    }
    let Some(wrench) = &args.tip_wrench else {
        return Ok(None);
    };
    let wrench: [f64; 6] = wrench.as_slice().try_into().map_err(|_| {
        CliError::Usage(format!(
            "--tip-wrench: expected 6 numbers, got {}",
            wrench.len()
        ))
    })?;
    if wrench.iter().any(|v| !v.is_finite()) {
        return Err(CliError::Usage(format!(
            "--tip-wrench: every value must be a finite number, got {wrench:?}"
        )));
    }
    let wrench = Vector6::from(wrench);
    domain
        .check_wrench(&wrench)
        .map_err(|e| CliError::Usage(format!("--tip-wrench: {}", e.message)))?;
    Ok(Some(wrench))
}

fn load_cells_of(
    args: &EmulateArgs,
    config: &pcr_config::Config,
) -> Result<Option<Box<dyn LoadCells>>, CliError> {
    let wrench = match tip_wrench_of(args, &config.robot.params)? {
        Some(wrench) => wrench,
        None if !args.tip_wrench_at.is_empty() => Vector6::zeros(),
        None => return Ok(None),
    };
    let errors = SensorErrors {
        noise_n: args.load_cell_noise_n,
        drift_n_per_min: args.load_cell_drift_n_per_min,
        repeatability_n: args.load_cell_repeatability_n,
    };
    errors.validate().map_err(|figure| {
        CliError::Usage(format!(
            "--load-cell-{figure}: must be a finite number >= 0 (noise {}, drift {}, \
             repeatability {})",
            errors.noise_n, errors.drift_n_per_min, errors.repeatability_n
        ))
    })?;
    let cells = KinetostaticLoadCells::new(config.robot.params.clone(), wrench).map_err(usage)?;
    let changes: Vec<(f64, Vector6<f64>)> = args
        .tip_wrench_at
        .iter()
        .map(|change| (change.at_s, change.wrench))
        .collect();
    let cells = ScheduledWrench::new(cells, &changes, LOAD_CELL_PERIOD_S);
    let imperfect = ImperfectLoadCells::new(cells, errors, LOAD_CELL_PERIOD_S, args.fault_seed);
    Ok(Some(Box::new(imperfect)))
}
