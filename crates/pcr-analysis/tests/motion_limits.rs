//! The isolated motion limits of prototype-406 (Sec. 3.8.3's analysis on the seed's large
//! prototype, which solves fast): every limit keeps every constraint, the robot's mirror
//! symmetry shows in the +y and -y limits, and a lower strain limit never reaches farther.
#![allow(clippy::unwrap_used)]

use pcr_analysis::motion_limits::{
    LimitSettings, Motion, MotionLimits, RayLimit, Stop, MAX_STEPS_PER_RAY,
};
use pcr_model::scenario::cold_forward;
use pcr_model::Robot;

fn limits(strain_limit: f64) -> (Robot, Vec<RayLimit>) {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config/prototype-406.toml"
    );
    let robot = Robot::new(pcr_config::load(path).unwrap().robot.params).unwrap();
    let (home, _) = cold_forward(&robot, &[0.0; 6]).unwrap();
    let mut settings = LimitSettings::for_robot(&robot, strain_limit);
    settings.step_m = 4e-3;
    settings.step_rad = 2f64.to_radians();
    let all = MotionLimits::new(robot.clone(), home, settings).all();
    (robot, all)
}

#[test]
fn every_limit_keeps_the_strain_limit_and_the_strokes_and_mirrors_in_y() {
    let (robot, all) = limits(0.005);
    assert_eq!(all.len(), 16);
    for l in &all {
        assert!(l.strain <= 0.005, "{l:?}");
        for (q, leg) in l.q_m.iter().zip(&robot.params().legs) {
            assert!((leg.stroke.min_m..=leg.stroke.max_m).contains(q), "{l:?}");
        }
        assert!(l.extent > 0.0, "{l:?}");
        if let Stop::Strain { .. } = l.stop {
            // Stopped within a sixteenth of a step of where the strain crosses the limit.
            assert!(l.strain > 0.004, "{l:?}");
        }
    }
    // The design is mirror-symmetric about the x-z plane: +y and -y reach equally far.
    let find = |m: Motion, sign: f64| {
        all.iter()
            .find(|l| l.motion == m && l.sign == sign)
            .unwrap()
            .extent
    };
    for m in [Motion::Translate(1), Motion::Rotate(0), Motion::Bend(1)] {
        let (plus, minus) = (find(m, 1.0), find(m, -1.0));
        assert!((plus - minus).abs() <= 0.02 * plus, "{m:?}: {plus} {minus}");
    }
}

#[test]
fn a_lower_strain_limit_never_reaches_farther() {
    let (_, loose) = limits(0.005);
    let (_, tight) = limits(0.0025);
    for (l, t) in loose.iter().zip(&tight) {
        assert_eq!((l.motion, l.sign), (t.motion, t.sign));
        assert!(t.extent <= l.extent + 1e-9, "{t:?} beyond {l:?}");
    }
    assert!(tight.iter().zip(&loose).any(|(t, l)| t.extent < l.extent));
}

/// A step of zero (a library caller's mistake) still ends: it is taken as the finest step,
/// a `MAX_STEPS_PER_RAY`-th of the ray.
#[test]
fn a_zero_step_still_ends_the_ray() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config/prototype-406.toml"
    );
    let robot = Robot::new(pcr_config::load(path).unwrap().robot.params).unwrap();
    let (home, _) = cold_forward(&robot, &[0.0; 6]).unwrap();
    let mut settings = LimitSettings::for_robot(&robot, 0.005);
    settings.step_rad = 0.0;
    let limit = MotionLimits::new(robot, home, settings).ray(Motion::Rotate(2), 1.0);
    assert!(limit.extent > 0.0, "{limit:?}");
    assert!(limit.solves <= MAX_STEPS_PER_RAY as usize + 64, "{limit:?}");
}
