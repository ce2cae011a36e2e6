//! The tip-marker calibration (seed Sec. 3.8.4) on made-up measurements whose truth is
//! known: the seed's calibrated `3T4` of Table 3.5, a calibration set shaped like the
//! seed's (neutral + 12 configurations x 3), and the MicronTracker's 0.2 mm RMS noise.

#![allow(clippy::unwrap_used, clippy::expect_used)] // helpers of tests

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use pcr_analysis::tip_marker::{
    CalibrationError, ErrorStats, EulerPose, MarkerSample, PoseError, PoseErrorStats, TipMarkerSet,
    SEED_CHARACTERISTIC_LENGTH_M, SEED_NOMINAL_LENGTH_M,
};
use proptest::prelude::*;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use rand_xorshift::XorShiftRng;

fn euler(xyz_mm: [f64; 3], deg: [f64; 3]) -> EulerPose {
    EulerPose {
        position_m: xyz_mm.map(|v| v * 1e-3),
        euler_xyz_rad: deg.map(f64::to_radians),
    }
}

/// Table 3.5: the drawings' `3T4` and the one the seed calibrated.
fn nominal() -> EulerPose {
    euler([-22.0, 0.0, 8.0], [0.0, 90.0, 90.0])
}
fn seed_calibrated() -> EulerPose {
    euler([-22.51, -1.86, 6.63], [7.5, 87.95, 84.46])
}

fn pose(xyz_mm: [f64; 3], rotation_deg: [f64; 3]) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(Vector3::from(xyz_mm.map(|v| v * 1e-3))),
        UnitQuaternion::from_scaled_axis(Vector3::from(rotation_deg.map(f64::to_radians))),
    )
}

/// The seed's set: neutral, then four translations, four rotations and four of both,
/// each three times, around a home 42 mm above the base.
fn calibration_poses() -> Vec<Isometry3<f64>> {
    let configurations = [
        ([3.0, 0.0, 42.0], [0.0, 0.0, 0.0]),
        ([-3.0, 0.0, 42.0], [0.0, 0.0, 0.0]),
        ([0.0, 3.0, 42.0], [0.0, 0.0, 0.0]),
        ([0.0, -3.0, 42.0], [0.0, 0.0, 0.0]),
        ([0.0, 0.0, 42.0], [10.0, 0.0, 0.0]),
        ([0.0, 0.0, 42.0], [-10.0, 0.0, 0.0]),
        ([0.0, 0.0, 42.0], [0.0, 10.0, 0.0]),
        ([0.0, 0.0, 42.0], [0.0, 0.0, 20.0]),
        ([3.0, 0.0, 41.5], [0.0, 10.0, 0.0]),
        ([-3.0, 0.0, 41.5], [0.0, -10.0, 0.0]),
        ([0.0, 3.0, 41.5], [-10.0, 0.0, 0.0]),
        ([0.0, -3.0, 41.5], [10.0, 0.0, 5.0]),
    ];
    let mut poses = vec![pose([0.0, 0.0, 42.0], [0.0; 3])];
    for (p, r) in configurations {
        poses.extend([pose(p, r); 3]);
    }
    poses
}

/// What the tracker would see of `predicted` poses with the true `3T4`, `1T2`, the base
/// marker at `base` in the tracker's frame, and noise of `position_rms_m` (3-D RMS) and
/// `rotation_rms_rad` (per axis) on each marker.
fn measured(
    predicted: &[Isometry3<f64>],
    truth: &EulerPose,
    base_in_robot: &Isometry3<f64>,
    position_rms_m: f64,
    rotation_rms_rad: f64,
) -> Vec<MarkerSample> {
    let mut rng = XorShiftRng::seed_from_u64(7);
    let along = Normal::new(0.0, position_rms_m / 3f64.sqrt()).unwrap();
    let about = Normal::new(0.0, rotation_rms_rad).unwrap();
    let mut noisy = |p: Isometry3<f64>| {
        let mut draw = |d: &Normal<f64>| {
            Vector3::new(d.sample(&mut rng), d.sample(&mut rng), d.sample(&mut rng))
        };
        let dp = draw(&along);
        let dr = draw(&about);
        // Position noise in the tracker's frame, rotation noise about the marker's origin.
        Translation3::from(dp) * p * UnitQuaternion::from_scaled_axis(dr)
    };
    let base = pose([120.0, -40.0, 600.0], [20.0, -160.0, 35.0]);
    predicted
        .iter()
        .map(|p| MarkerSample {
            predicted: *p,
            base_marker: noisy(base),
            tip_marker: noisy(base * base_in_robot.inverse() * p * truth.isometry().inverse()),
        })
        .collect()
}

fn set(samples: Vec<MarkerSample>, base_in_robot: Isometry3<f64>) -> TipMarkerSet {
    TipMarkerSet {
        base_marker_in_robot: base_in_robot,
        characteristic_length_m: SEED_CHARACTERISTIC_LENGTH_M,
        samples,
    }
}

/// Position (m) and rotation (rad) between two `3T4`s.
fn apart(a: &EulerPose, b: &EulerPose) -> PoseError {
    PoseError::between(&a.isometry(), &b.isometry())
}

#[test]
fn without_noise_the_true_transform_is_recovered_exactly() {
    let base_in_robot = pose([0.0, -35.0, -5.0], [0.0, 0.0, 90.0]);
    let samples = measured(
        &calibration_poses(),
        &seed_calibrated(),
        &base_in_robot,
        0.0,
        0.0,
    );
    let set = set(samples, base_in_robot);
    let calibration = set.calibrate(&nominal()).unwrap();
    let error = apart(&calibration.calibrated, &seed_calibrated());
    assert!(error.position_m < 1e-6, "{error:?}");
    assert!(error.rotation_rad < 1e-5, "{error:?}");
    assert!(
        calibration.cost_m2 < 1e-12 && calibration.cost_initial_m2 > 1e-6,
        "{calibration:?}"
    );
    let residual = PoseErrorStats::of(
        &set.errors(&calibration.calibrated.isometry()),
        SEED_NOMINAL_LENGTH_M,
    );
    assert!(residual.position_m.max < 1e-6, "{residual:?}");
}

#[test]
fn with_the_trackers_noise_37_poses_recover_it_within_0_3_mm_and_0_5_deg() {
    let base_in_robot = pose([0.0, -35.0, -5.0], [0.0, 0.0, 90.0]);
    // MicronTracker H3-60: 0.2 mm RMS; a 6-DOF marker's orientation about 0.1 deg RMS.
    let samples = measured(
        &calibration_poses(),
        &seed_calibrated(),
        &base_in_robot,
        0.2e-3,
        0.1f64.to_radians(),
    );
    assert_eq!(samples.len(), 37);
    let set = set(samples, base_in_robot);
    let calibration = set.calibrate(&nominal()).unwrap();
    let error = apart(&calibration.calibrated, &seed_calibrated());
    assert!(error.position_m < 0.3e-3, "{error:?}");
    assert!(error.rotation_rad < 0.5f64.to_radians(), "{error:?}");
    // What is left is the noise: about sqrt(2) x 0.2 mm of two markers.
    let residual = PoseErrorStats::of(
        &set.errors(&calibration.calibrated.isometry()),
        SEED_NOMINAL_LENGTH_M,
    );
    assert!(
        (0.15e-3..0.6e-3).contains(&residual.position_m.rms),
        "{residual:?}"
    );
}

#[test]
fn statistics_are_the_tables_mean_deviation_rms_and_maximum() {
    let stats = ErrorStats::of([1.0, 2.0, 3.0, 6.0].into_iter());
    assert_eq!(stats.mean, 3.0);
    assert!((stats.std - (14.0f64 / 3.0).sqrt()).abs() < 1e-12);
    assert!((stats.rms - 12.5f64.sqrt()).abs() < 1e-12);
    assert_eq!(stats.max, 6.0);
    let errors = [PoseError {
        position_m: 0.42e-3,
        rotation_rad: 0.0,
    }];
    let table = PoseErrorStats::of(&errors, SEED_NOMINAL_LENGTH_M);
    assert!((table.position_percent.mean - 1.0).abs() < 1e-9);
    assert_eq!(table.poses, 1);
}

#[test]
fn too_few_poses_and_non_finite_ones_are_errors() {
    let base_in_robot = Isometry3::identity();
    let mut samples = measured(&calibration_poses(), &nominal(), &base_in_robot, 0.0, 0.0);
    assert_eq!(
        set(samples[..5].to_vec(), base_in_robot).calibrate(&nominal()),
        Err(CalibrationError::TooFewPoses(5))
    );
    samples[3].tip_marker.translation.vector.x = f64::NAN;
    assert_eq!(
        set(samples, base_in_robot).calibrate(&nominal()),
        Err(CalibrationError::NotFinite(4))
    );
}

proptest! {
    #[test]
    fn euler_angles_round_trip(
        x in -0.1..0.1f64, y in -0.1..0.1f64, z in -0.1..0.1f64,
        a in -179.0..179.0f64, b in -89.0..89.0f64, c in -179.0..179.0f64,
    ) {
        let p = euler([x * 1e3, y * 1e3, z * 1e3], [a, b, c]);
        let back = EulerPose::of(&p.isometry());
        for k in 0..3 {
            prop_assert!((back.position_m[k] - p.position_m[k]).abs() < 1e-12);
            prop_assert!((back.euler_xyz_rad[k] - p.euler_xyz_rad[k]).abs() < 1e-9);
        }
    }
}

#[test]
fn the_euler_convention_is_rotations_about_the_moving_x_y_z() {
    // Rx(90) then Ry'(90): the body's z ends along the base's -... as eul2rotm 'XYZ'.
    let r = euler([0.0; 3], [90.0, 90.0, 0.0])
        .isometry()
        .rotation
        .to_rotation_matrix();
    let expected = nalgebra::Matrix3::new(0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0);
    assert!((r.into_inner() - expected).abs().max() < 1e-12, "{r}");
}
