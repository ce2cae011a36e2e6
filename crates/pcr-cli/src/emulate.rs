//! `pcr emulate`: the emulated actuator board on a pseudo-terminal, for `pcrd`, the test
//! clients and anyone without the hardware. The firmware's own C++ logic runs natively
//! against simulated L12 actuators (or, with `--simavr`, the real Mega ELF runs in
//! simavr); the first line of stdout is `link: <pty path>`, and it runs until killed.

use std::io::Write;
use std::path::PathBuf;

use nalgebra::Vector6;
use pcr_board::{
    run, BoardOptions, EmulatorOptions, FaultOptions, KinetostaticLoadCells, LineFaults, LoadCells,
    Pacing, PlantConfig, SimavrBoard, SimavrOptions, SlowActuator,
};

use crate::{CliError, Outcome};

/// Arguments of `pcr emulate`.
#[derive(Debug, clap::Args)]
pub struct EmulateArgs {
    /// Robot (and session) configuration: the jaws are wired as its `[teleop.gripper]`
    /// says, the load cells use its robot, the line rate is its `[link] baud`.
    #[arg(long)]
    pub config: PathBuf,
    /// Also make this symlink point at the pty (a fixed path to open).
    #[arg(long)]
    pub link: Option<PathBuf>,
    /// Run the real firmware ELF in simavr instead of the native core (needs
    /// `make -C firmware`).
    #[arg(long)]
    pub simavr: bool,
    /// Where `make -C firmware` put the ELF and the simavr host.
    #[arg(long, default_value = "firmware")]
    pub firmware_dir: PathBuf,
    /// Load cells on the legs reading the forces of this tip wrench `Fx,Fy,Fz,Mx,My,Mz`
    /// (N, N*m, global frame), computed with the kinetostatics model.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true, num_args = 1)]
    pub tip_wrench: Option<Vec<f64>>,
    /// Probability that a byte is dropped, in each direction.
    #[arg(long, default_value_t = 0.0)]
    pub drop_rate: f64,
    /// Probability that a byte has bits flipped, in each direction.
    #[arg(long, default_value_t = 0.0)]
    pub corrupt_rate: f64,
    /// Probability that the line stalls before a byte, in each direction.
    #[arg(long, default_value_t = 0.0)]
    pub delay_rate: f64,
    /// Length of one stall, ms.
    #[arg(long, default_value_t = 0.0)]
    pub delay_ms: f64,
    /// Seed of the byte faults (a failing run replays exactly).
    #[arg(long, default_value_t = 0)]
    pub fault_seed: u64,
    /// Jam actuator I from the start (repeatable).
    #[arg(long = "stuck", value_name = "I")]
    pub stuck: Vec<usize>,
    /// Slow actuator I to a fraction of its speed, `I:SCALE` (repeatable).
    #[arg(long = "slow", value_name = "I:SCALE", value_parser = parse_slow)]
    pub slow: Vec<SlowActuator>,
    /// Board time (s) at which the board resets itself.
    #[arg(long)]
    pub reset_at_s: Option<f64>,
    /// Board time (s) at which the pty is closed (unplug).
    #[arg(long)]
    pub unplug_at_s: Option<f64>,
    /// Board time (s) from which no telemetry is sent.
    #[arg(long)]
    pub mute_telemetry_at_s: Option<f64>,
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

/// Runs `pcr emulate` until killed (or, natively, until the board stops).
pub fn run_emulator(args: &EmulateArgs) -> Result<Outcome, CliError> {
    let config = pcr_config::load(&args.config)?;
    let plant = plant_of(&config)?;
    let announce = |link: &std::path::Path| {
        let mut out = std::io::stdout().lock();
        // The first line is the contract with scripts; flush it before anything else.
        let _ = writeln!(out, "link: {}", link.display()).and_then(|()| out.flush());
    };
    if args.simavr {
        let options = SimavrOptions::in_firmware_dir(&args.firmware_dir, plant, args.link.clone());
        let board = SimavrBoard::start(&options).map_err(|e| CliError::Usage(e.to_string()))?;
        announce(board.link_path());
        board.wait().map_err(|e| CliError::Usage(e.to_string()))?;
        return Ok(Outcome::Success);
    }
    let options = EmulatorOptions {
        board: BoardOptions {
            plant,
            baud: config.session.as_ref().map_or(115_200, |s| s.link.baud),
            faults: faults_of(args),
            load_cell_period_s: 0.01,
        },
        link: args.link.clone(),
        pacing: Pacing::WallClock,
    };
    let load_cells = load_cells_of(args, &config)?;
    run(&options, load_cells, announce).map_err(|e| CliError::Usage(e.to_string()))?;
    Ok(Outcome::Success)
}

/// The shipped L12 plant, with the jaws wired as the config's gripper when it has one.
fn plant_of(config: &pcr_config::Config) -> Result<PlantConfig, CliError> {
    let plant = match &config.session {
        Some(session) => pcrd::emulate::plant_for(&session.teleop.gripper),
        None => PlantConfig::shipped().map_err(pcrd::emulate::EmulateError::from),
    };
    plant.map_err(|e| CliError::Usage(e.to_string()))
}

fn faults_of(args: &EmulateArgs) -> FaultOptions {
    let line = LineFaults {
        drop_rate: args.drop_rate,
        corrupt_rate: args.corrupt_rate,
        ..LineFaults::default()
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

fn load_cells_of(
    args: &EmulateArgs,
    config: &pcr_config::Config,
) -> Result<Option<Box<dyn LoadCells>>, CliError> {
    let Some(wrench) = &args.tip_wrench else {
        return Ok(None);
    };
    let wrench: [f64; 6] = wrench.as_slice().try_into().map_err(|_| {
        CliError::Usage(format!(
            "--tip-wrench: expected 6 numbers, got {}",
            wrench.len()
        ))
    })?;
    let cells = KinetostaticLoadCells::new(config.robot.params.clone(), Vector6::from(wrench))
        .map_err(|e| CliError::Usage(e.to_string()))?;
    Ok(Some(Box::new(cells)))
}
