//! The simulated plant (firmware/plant, C) through its Rust owner: speed,
//! friction, end stops, backlash, potentiometer, faults, jaws, parameter files.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers outside #[test] fns

use pcr_board::{Plant, PlantConfig, PlantParams};

const LEG: usize = 0;
const CABLE_A: usize = 6;
const CABLE_B: usize = 7;

fn config() -> PlantConfig {
    PlantConfig::shipped().unwrap()
}

fn plant_with(edit: impl FnOnce(&mut PlantConfig)) -> Plant {
    let mut config = config();
    edit(&mut config);
    Plant::new(&config.to_params().unwrap()).unwrap()
}

fn run(plant: &mut Plant, seconds: f64) {
    let steps = (seconds / plant.step_s()).round() as usize;
    for _ in 0..steps {
        plant.step();
    }
}

/// Without play every rod follows its nut at once (isolates other effects).
fn without_backlash(config: &mut PlantConfig) {
    for model in config.models.values_mut() {
        model.backlash_mm = 0.0;
    }
}

fn leg_model(config: &PlantConfig) -> &pcr_board::ActuatorModel {
    &config.models["leg"]
}

#[test]
fn the_shipped_plant_is_the_seed_robot() {
    let config = config();
    assert_eq!(config.actuators.len(), 10);
    assert_eq!(config.jaws.len(), 2);
    let strokes: Vec<f64> = config
        .actuators
        .iter()
        .map(|a| config.models[&a.model].stroke_mm)
        .collect();
    assert_eq!(
        strokes,
        [10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 50.0, 50.0, 50.0, 50.0]
    );
    let plant = Plant::new(&config.to_params().unwrap()).unwrap();
    assert!((plant.position_m(LEG) - 0.005).abs() < 1e-12);
    assert!((plant.position_m(CABLE_A) - 0.025).abs() < 1e-12);
}

#[test]
fn steady_speed_is_proportional_to_duty_above_static_friction() {
    let config = config();
    let model = leg_model(&config).clone();
    let mut plant = Plant::new(&config.to_params().unwrap()).unwrap();
    let speed_at = |plant: &mut Plant, duty: f64| {
        plant.set_duty(LEG, duty);
        run(plant, 0.2); // ten time constants
        let before = plant.position_m(LEG);
        run(plant, 0.1);
        (plant.position_m(LEG) - before) / 0.1 * 1e3
    };
    let full = speed_at(&mut plant, 1.0);
    assert!(
        (full - model.no_load_speed_mm_s).abs() < 1e-4 * model.no_load_speed_mm_s,
        "{full}"
    );
    let half_duty = 0.5 * (1.0 + model.start_duty);
    let half = speed_at(&mut plant, -half_duty);
    assert!(
        (half + 0.5 * model.no_load_speed_mm_s).abs() < 1e-4 * model.no_load_speed_mm_s,
        "{half}"
    );
    let before = plant.position_m(LEG);
    plant.set_duty(LEG, 0.9 * model.start_duty);
    run(&mut plant, 0.5);
    // Below the start duty the speed decays to rest: v * tau of coasting (within discretisation).
    let coast_m = (plant.position_m(LEG) - before).abs();
    let expected_m = half.abs() * 1e-3 * model.time_constant_ms * 1e-3;
    assert!(
        (coast_m / expected_m - 1.0).abs() < 0.03,
        "{coast_m} vs {expected_m}"
    );
    let stopped = plant.position_m(LEG);
    run(&mut plant, 0.5);
    assert_eq!(plant.position_m(LEG), stopped, "and then holds still");
}

#[test]
fn a_load_slows_the_motor_and_stalls_it_at_the_stall_force() {
    let config = config();
    let model = leg_model(&config).clone();
    let mut plant = Plant::new(&config.to_params().unwrap()).unwrap();
    plant.set_duty(LEG, 1.0);
    plant.set_load_n(LEG, 0.5 * model.stall_force_n);
    run(&mut plant, 0.2);
    let before = plant.position_m(LEG);
    run(&mut plant, 0.1);
    let speed = (plant.position_m(LEG) - before) / 0.1 * 1e3;
    assert!(
        (speed - 0.5 * model.no_load_speed_mm_s).abs() < 1e-4 * model.no_load_speed_mm_s,
        "{speed}"
    );
    plant.set_load_n(LEG, 2.0 * model.stall_force_n);
    run(&mut plant, 0.5);
    let stalled = plant.position_m(LEG);
    run(&mut plant, 0.1);
    assert_eq!(
        plant.position_m(LEG),
        stalled,
        "stalled, and never back-driven"
    );
}

#[test]
fn end_stops_hold_the_rod_inside_its_stroke() {
    let mut plant = plant_with(|_| {});
    plant.set_duty(LEG, 1.0);
    run(&mut plant, 1.5);
    assert_eq!(plant.position_m(LEG), 0.010);
    plant.set_duty(LEG, -1.0);
    run(&mut plant, 1.5);
    assert_eq!(plant.position_m(LEG), 0.0);
}

#[test]
fn backlash_delays_the_rod_after_a_reversal() {
    let config = config();
    let model = leg_model(&config).clone();
    let mut plant = plant_with(|c| c.models.get_mut("leg").unwrap().time_constant_ms = 0.0);
    plant.set_duty(LEG, 1.0);
    run(&mut plant, 0.1);
    let turn = plant.position_m(LEG);
    plant.set_duty(LEG, -1.0);
    // The nut crosses the whole play before the rod moves.
    let crossing_s = model.backlash_mm / model.no_load_speed_mm_s;
    run(&mut plant, 0.95 * crossing_s);
    assert_eq!(plant.position_m(LEG), turn);
    run(&mut plant, 0.1 * crossing_s + 0.01);
    assert!(plant.position_m(LEG) < turn);
}

#[test]
fn the_pot_is_linear_quantized_and_its_noise_is_seeded() {
    let mut quiet = plant_with(|c| {
        let leg = c.models.get_mut("leg").unwrap();
        leg.pot_noise_mv = 0.0;
        leg.pot_linearity = 0.0;
    });
    // 5 mm of 10: halfway between 100 and 4900 mV = 2500 mV = 512 counts.
    assert_eq!(quiet.pot_mv(LEG), 2500.0);
    assert_eq!(quiet.adc_counts(LEG), 512);
    let samples = |seed: u64| {
        let mut plant = plant_with(|c| {
            c.seed = seed;
            c.models.get_mut("leg").unwrap().pot_linearity = 0.0;
        });
        (0..2000).map(|_| plant.pot_mv(LEG)).collect::<Vec<f64>>()
    };
    let a = samples(7);
    assert_eq!(a, samples(7));
    assert_ne!(a, samples(8));
    let mean = a.iter().sum::<f64>() / a.len() as f64;
    let sd = (a.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / a.len() as f64).sqrt();
    assert!((mean - 2500.0).abs() < 0.2, "{mean}");
    assert!(
        (sd - config().models["leg"].pot_noise_mv).abs() < 0.15,
        "{sd}"
    );
}

#[test]
fn linearity_error_peaks_mid_stroke_and_vanishes_at_the_ends() {
    let mut plant = plant_with(|c| c.models.get_mut("leg").unwrap().pot_noise_mv = 0.0);
    let lin = config().models["leg"].pot_linearity;
    let deviation = (plant.pot_mv(LEG) - 2500.0) / 4800.0;
    assert!((deviation - lin).abs() < 1e-12, "{deviation}");
    plant.set_duty(LEG, -1.0);
    run(&mut plant, 1.0);
    assert!((plant.pot_mv(LEG) - 100.0).abs() < 1e-9);
}

/// The open-wire margin of config/gripper-pcr.toml (`pot_margin_counts`).
const POT_MARGIN_COUNTS: u16 = 10;

#[test]
fn pots_read_clear_of_the_open_wire_margin_at_both_end_stops_and_a_rail_when_open() {
    let mut plant = config()
        .to_params()
        .map(|p| Plant::new(&p).unwrap())
        .unwrap();
    let plausible = POT_MARGIN_COUNTS..=1023 - POT_MARGIN_COUNTS;
    for (duty, end) in [(-1.0, "retracted"), (1.0, "extended")] {
        for i in [LEG, CABLE_A] {
            plant.set_duty(i, duty);
        }
        run(&mut plant, 5.0); // a cable's 25 mm at 12 mm/s, and then some
        for i in [LEG, CABLE_A] {
            let counts: Vec<u16> = (0..2000).map(|_| plant.adc_counts(i)).collect();
            let (lo, hi) = (counts.iter().min().unwrap(), counts.iter().max().unwrap());
            assert!(
                plausible.contains(lo) && plausible.contains(hi),
                "actuator {i} {end}: counts {lo}..={hi}"
            );
        }
    }
    plant.set_pot_open(LEG, true);
    assert_eq!(plant.adc_counts(LEG), 0);
    assert!(
        plausible.contains(&plant.adc_counts(CABLE_A)),
        "the other pots read on"
    );
    plant.set_pot_open(LEG, false);
    assert!(plausible.contains(&plant.adc_counts(LEG)));
}

#[test]
fn stuck_and_slow_actuators() {
    let mut plant = plant_with(without_backlash);
    plant.set_stuck(LEG, true);
    plant.set_speed_scale(1, 0.25);
    for i in [LEG, 1, 2] {
        plant.set_duty(i, 1.0);
    }
    run(&mut plant, 0.2);
    assert_eq!(plant.position_m(LEG), 0.005);
    let slow = plant.position_m(1) - 0.005;
    let nominal = plant.position_m(2) - 0.005;
    assert!((slow / nominal - 0.25).abs() < 1e-9, "{slow} vs {nominal}");
    plant.set_stuck(LEG, false);
    run(&mut plant, 0.1);
    assert!(plant.position_m(LEG) > 0.005);
}

#[test]
fn a_jaw_turns_with_differential_cable_motion_only() {
    let config = config();
    let diameter_m = config.jaws[0].pulley_diameter_mm * 1e-3;
    let leg_a = usize::from(config.jaws[0].leg_a.unwrap());
    let mut plant = plant_with(without_backlash);
    // Cable a out, cable b in, 0.1 s at full speed each: 1.2 mm apiece.
    plant.set_duty(CABLE_A, 1.0);
    plant.set_duty(CABLE_B, -1.0);
    run(&mut plant, 0.1);
    plant.set_duty(CABLE_A, 0.0);
    plant.set_duty(CABLE_B, 0.0);
    run(&mut plant, 0.2);
    let differential = (plant.position_m(CABLE_A) - 0.025) - (plant.position_m(CABLE_B) - 0.025);
    let angle = plant.jaw_angle_rad(0);
    assert!(differential > 0.002);
    // Each end winds (D/2) * angle: the differential of the two ends is D * angle.
    assert!((angle - differential / diameter_m).abs() < 1e-12);
    assert_eq!(plant.jaw_angle_rad(1), 0.0, "the other jaw did not move");
    // A leg and the cable in its tube moving together leave the jaw alone.
    let cable_before = plant.position_m(CABLE_A);
    let leg_before = plant.position_m(leg_a);
    plant.set_duty(CABLE_A, 1.0);
    plant.set_duty(leg_a, 1.0);
    run(&mut plant, 0.1);
    let moved = plant.position_m(CABLE_A) - cable_before;
    assert!((moved - (plant.position_m(leg_a) - leg_before)).abs() < 1e-12);
    assert!(moved > 0.0008, "{moved}");
    assert!((plant.jaw_angle_rad(0) - angle).abs() < 1e-12);
}

#[test]
fn parameter_files_round_trip_exactly() {
    let params = config().to_params().unwrap();
    let path = std::env::temp_dir().join(format!("pcr-plant-{}.cfg", std::process::id()));
    params.save(&path).unwrap();
    assert_eq!(PlantParams::load(&path).unwrap(), params);
    std::fs::write(&path, "actuator.0.stroke_m = -1\n").unwrap();
    assert!(PlantParams::load(&path).is_err(), "validated on load");
    std::fs::write(&path, "actuator.0.no_such_key = 1\n").unwrap();
    assert!(PlantParams::load(&path).is_err());
    std::fs::remove_file(&path).unwrap();
}

#[test]
fn bad_configurations_are_refused_with_a_reason() {
    let mut config = config();
    config.actuators[3].model = "l99".into();
    assert!(config.to_params().unwrap_err().to_string().contains("l99"));
    let mut config = PlantConfig::shipped().unwrap();
    config.models.get_mut("cable").unwrap().start_duty = 1.5;
    assert!(config.to_params().is_err());
    let mut config = PlantConfig::shipped().unwrap();
    config.jaws[0].cable_b = config.jaws[0].cable_a;
    assert!(config.to_params().is_err());
    assert!(
        PlantConfig::from_toml("step_us = 1").is_err(),
        "missing fields"
    );
}

#[test]
fn a_pot_mounted_off_its_models_span_reads_its_own_voltages_at_the_end_stops() {
    let mut plant = plant_with(|c| {
        c.models.get_mut("leg").unwrap().pot_noise_mv = 0.0;
        c.actuators[1].pot_low_mv = Some(300.0);
        c.actuators[1].pot_high_mv = Some(4700.0);
    });
    for (duty, own_mv, model_mv) in [(-1.0, 300.0, 100.0), (1.0, 4700.0, 4900.0)] {
        plant.set_duty(0, duty);
        plant.set_duty(1, duty);
        run(&mut plant, 1.5); // 10 mm at 12 mm/s: at the end stop
        assert!((plant.pot_mv(1) - own_mv).abs() < 1e-9, "the offset pot");
        assert!(
            (plant.pot_mv(0) - model_mv).abs() < 1e-9,
            "its neighbour keeps the model's"
        );
    }
    // And the simavr host's parameter file carries it.
    let config = {
        let mut c = config();
        c.actuators[1].pot_low_mv = Some(300.0);
        c
    };
    let params = config.to_params().unwrap();
    let file = std::env::temp_dir().join(format!("pcr-plant-pot-{}.txt", std::process::id()));
    params.save(&file).unwrap();
    assert_eq!(PlantParams::load(&file).unwrap(), params);
    let _ = std::fs::remove_file(&file);
}
