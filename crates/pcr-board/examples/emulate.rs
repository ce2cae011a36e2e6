//! A stand-in for `pcr emulate` until the CLI is wired: starts the native
//! emulated board (or, with --simavr, the real ELF in simavr), prints
//! `link: <path>` as its first stdout line and runs until killed.
//!
//! cargo run -p pcr-board --example emulate -- [--link PATH] [--simavr] [--plant FILE.toml]

use std::path::PathBuf;
use std::process::ExitCode;

use pcr_board::{
    run, BoardOptions, EmulatorOptions, FaultOptions, Pacing, PlantConfig, SimavrBoard,
    SimavrOptions,
};

struct Args {
    link: Option<PathBuf>,
    simavr: bool,
    plant: Option<PathBuf>,
}

fn parse() -> Result<Args, String> {
    let mut args = Args {
        link: None,
        simavr: false,
        plant: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(arg) = it.next() {
        match arg.as_str() {
            "--simavr" => args.simavr = true,
            "--link" => args.link = Some(it.next().ok_or("--link needs a path")?.into()),
            "--plant" => args.plant = Some(it.next().ok_or("--plant needs a file")?.into()),
            other => return Err(format!("unknown argument {other}")),
        }
    }
    Ok(args)
}

fn plant(path: Option<&PathBuf>) -> Result<PlantConfig, String> {
    match path {
        None => PlantConfig::shipped().map_err(|e| e.to_string()),
        Some(path) => {
            let text =
                std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
            PlantConfig::from_toml(&text).map_err(|e| format!("{}: {e}", path.display()))
        }
    }
}

fn main_result() -> Result<(), String> {
    let args = parse()?;
    let plant = plant(args.plant.as_ref())?;
    if args.simavr {
        let firmware = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../firmware");
        let options = SimavrOptions::in_firmware_dir(&firmware, plant, args.link);
        let board = SimavrBoard::start(&options).map_err(|e| e.to_string())?;
        println!("link: {}", board.link_path().display());
        board.wait().map_err(|e| e.to_string())?;
        return Ok(());
    }
    let options = EmulatorOptions {
        board: BoardOptions {
            plant,
            baud: 115_200,
            faults: FaultOptions::default(),
            load_cell_period_s: 0.01,
        },
        link: args.link,
        pacing: Pacing::WallClock,
    };
    run(&options, None, |link| println!("link: {}", link.display())).map_err(|e| e.to_string())?;
    Ok(())
}

fn main() -> ExitCode {
    match main_result() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("emulate: {e}");
            ExitCode::FAILURE
        }
    }
}
