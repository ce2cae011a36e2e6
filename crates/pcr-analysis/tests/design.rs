//! The Sec. 4.4 study: the scaling laws of the Pi groups and the surrogate fit.
#![allow(clippy::unwrap_used)]

use pcr_analysis::design::{
    nominal_compliance_xx, seed_pattern, study_point, sweep, StudyGrid, Surrogate,
};
use pcr_model::{BaseConfig, CrossSection, RobotParams};

fn prototype() -> RobotParams {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config/prototype-406.toml"
    );
    pcr_config::load(path).unwrap().robot.params
}

/// `params` with every length scaled by `lengths` and the wire diameter by `wire`.
fn scaled(params: &RobotParams, lengths: f64, wire: f64) -> RobotParams {
    let mut p = params.clone();
    p.nominal_length_m *= lengths;
    for leg in &mut p.legs {
        leg.base_position_m *= lengths;
        leg.attachment_m *= lengths;
    }
    if let BaseConfig::BasePlate {
        straight_length_behind_plate_m,
    } = &mut p.base
    {
        *straight_length_behind_plate_m *= lengths;
    }
    match &mut p.rod.section {
        CrossSection::SolidWire { radius_m } => *radius_m *= wire,
        other => panic!("the prototype has a solid wire, not {other:?}"),
    }
    p
}

#[test]
fn the_seed_pattern_reproduces_the_prototype_geometry_at_ten_degrees() {
    let p = prototype();
    let design = seed_pattern(&p, 10f64.to_radians(), 0.087).unwrap();
    for (ours, theirs) in design.legs.iter().zip(&p.legs) {
        assert!((ours.base_position_m - theirs.base_position_m).norm() < 1e-12);
        assert!((ours.attachment_m - theirs.attachment_m).norm() < 1e-12);
    }
}

#[test]
fn compliance_scales_as_the_pi_groups_say() {
    let p = prototype();
    let c = nominal_compliance_xx(&p).unwrap();
    // Every length and the wire by k: C_xx by 1/k (exact for similar elastic bodies).
    let k = 2.0;
    let c_all = nominal_compliance_xx(&scaled(&p, k, k)).unwrap();
    assert!((c_all * k / c - 1.0).abs() < 1e-3, "{c} {c_all}");
    // L and r by k, the wire kept: C_xx by k^3 as far as bending dominates. Extension and
    // shear of the rods (compliance growing as k, not k^3) are outside the seed's groups:
    // here they make the k^3 law 1.5 % high at k = 2.
    let c_long = nominal_compliance_xx(&scaled(&p, k, 1.0)).unwrap();
    let ratio = c_long / (c * k.powi(3));
    assert!(ratio < 1.0 && ratio > 0.97, "{c} {c_long}");
    // So Pi_3 is the same for all three.
    let pi3 = |params: &RobotParams| study_point(params, 10.0, 0.087 / 0.406).unwrap().pi3;
    let (a, b) = (pi3(&p), pi3(&scaled(&p, k, 1.0)));
    assert!((a / b - 1.0).abs() < 3e-2, "{a} {b}");
}

#[test]
fn straight_equally_spaced_legs_are_six_guided_beams() {
    // theta = 30 deg: six vertical rods clamped in direction at both ends translate like
    // guided beams, 12 EI / L^3 each: Pi_3 = 1/72 whatever the aspect ratio.
    let p = prototype();
    for aspect in [0.0625, 0.4] {
        let pi3 = study_point(&p, 30.0, aspect).unwrap().pi3;
        assert!((pi3 * 72.0 - 1.0).abs() < 5e-3, "{pi3}");
    }
}

#[test]
fn a_small_sweep_fits_with_r_squared_in_the_unit_interval() {
    let p = prototype();
    let grid = StudyGrid::seed_ranges(9, 3);
    let ticks = std::sync::atomic::AtomicUsize::new(0);
    let points: Vec<_> = sweep(&p, &grid, &|| {
        ticks.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    })
    .into_iter()
    .map(Result::unwrap)
    .collect();
    assert_eq!(points.len(), 27);
    assert_eq!(ticks.into_inner(), 27);
    let fit = Surrogate::fit(&points).unwrap();
    assert!(
        fit.score.r_squared >= 0.0 && fit.score.r_squared <= 1.0,
        "{}",
        fit.score.r_squared
    );
    assert!(fit.score.r_squared > 0.9, "{fit:?}");
    for point in &points {
        let error = (fit.eval(point.offset_deg, point.aspect_ratio) / point.pi3 - 1.0).abs();
        assert!(100.0 * error <= fit.score.max_percent_error + 1e-9);
    }
    // Too few points for 21 coefficients.
    assert!(Surrogate::fit(&points[..10]).is_none());
}
