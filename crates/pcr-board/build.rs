//! Compiles the firmware's own HAL-free C++ logic (firmware/core) and the
//! simulated plant (firmware/plant) into this crate, so the emulated board
//! runs exactly the code that runs on the Mega.

use std::error::Error;
use std::fs;
use std::path::{Path, PathBuf};

fn sources(dir: &Path, extension: &str) -> Result<Vec<PathBuf>, Box<dyn Error>> {
    let mut found = Vec::new();
    for entry in fs::read_dir(dir)? {
        let path = entry?.path();
        if path.extension().is_some_and(|e| e == extension) {
            found.push(path);
        }
    }
    found.sort();
    Ok(found)
}

fn main() -> Result<(), Box<dyn Error>> {
    let manifest = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR")?);
    let firmware = manifest.join("../../firmware");
    let core = firmware.join("core");
    let plant = firmware.join("plant");
    println!("cargo:rerun-if-changed={}", core.display());
    println!("cargo:rerun-if-changed={}", plant.display());
    for file in sources(&core, "h")?
        .iter()
        .chain(sources(&plant, "h")?.iter())
    {
        println!("cargo:rerun-if-changed={}", file.display());
    }

    let plant_sources = sources(&plant, "c")?;
    for file in &plant_sources {
        println!("cargo:rerun-if-changed={}", file.display());
    }
    cc::Build::new()
        .files(&plant_sources)
        .include(&plant)
        .flag_if_supported("-std=c99")
        .warnings(true)
        .extra_warnings(true)
        .compile("pcr_plant");

    let core_sources = sources(&core, "cpp")?;
    for file in &core_sources {
        println!("cargo:rerun-if-changed={}", file.display());
    }
    cc::Build::new()
        .cpp(true)
        .files(&core_sources)
        .include(&core)
        .flag_if_supported("-std=c++11")
        .flag_if_supported("-fno-exceptions")
        .flag_if_supported("-fno-rtti")
        .warnings(true)
        .compile("pcr_firmware_core");
    Ok(())
}
