//! Invariants of small workspace sweeps (3^6 and 4^6 samples): the 3-fold symmetry of
//! the design shows in the cloud, strain-limited volumes are inside reachable ones, a +x
//! tip load moves the cloud to +x, shards merge to the whole run, and the gripper PCR's
//! walk stays on its natural branch and, in a block of its 8^6 sweep, on stable
//! equilibria.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::HashMap;

use nalgebra::{Rotation3, Vector3, Vector6};
use pcr_model::{Robot, StrokeLimits};
use pcr_workspace::{MergeError, Part, PoseStatus, Shard, SweepError, SweepSpec, MIN_VOXEL_EDGE_M};

/// `config` (a file of `config/`) with every leg's stroke cut to `+-stroke_mm` around
/// home, swept at `per_leg` positions per leg.
fn robot(config: &str, stroke_mm: f64, per_leg: usize) -> SweepSpec {
    let mut params = config_params(config);
    for leg in &mut params.legs {
        leg.stroke = StrokeLimits {
            min_m: -stroke_mm * 1e-3,
            max_m: stroke_mm * 1e-3,
        };
    }
    SweepSpec::new(config, Robot::new(params).unwrap(), per_leg)
}

/// The robot of `config` (a file of `config/`) as shipped.
fn config_params(config: &str) -> pcr_model::RobotParams {
    let path = format!("{}/../../config/{config}.toml", env!("CARGO_MANIFEST_DIR"));
    pcr_config::load(&path).unwrap().robot.params
}

/// Prototype-406 at +-15 mm of its 400 mm stroke, where it has one equilibrium per
/// actuation (see the symmetry test), with 2 mm voxels (its default 10 mm would hold the
/// whole cloud in a few).
fn prototype(per_leg: usize) -> SweepSpec {
    let mut spec = robot("prototype-406", 15.0, per_leg);
    spec.voxel_edge_m = 2e-3;
    spec
}

/// Rotating prototype-406 by 120 deg about z maps leg i onto leg i + 2 (base holes at
/// -10, 10, 110, 130, 230, 250 deg, platform attachments likewise). The sample whose leg
/// i + 2 takes leg i's position must then have the end effector at the rotated position,
/// although the walk reaches the two samples along different paths: a jump to another
/// branch on either path would show as a mismatch of millimetres. Within +-15 mm the
/// robot has one equilibrium per actuation; from about +-30 mm on it has several that
/// break the symmetry (docs/workspace.md), and which one a walk finds depends on its path.
#[test]
fn the_three_fold_symmetric_prototype_gives_a_three_fold_symmetric_cloud() {
    let spec = prototype(3);
    let output = spec.run(Shard::WHOLE, true, &|_| {}).unwrap();
    let to_um = |q: f64| (q * 1e6).round() as i64;
    let by_q: HashMap<Vec<i64>, Vector3<f64>> = (output.records.iter())
        .filter(|r| r.status.reached())
        .map(|r| (r.q_m.iter().map(|q| to_um(*q)).collect(), r.position_m))
        .collect();
    assert_eq!(
        by_q.len(),
        729,
        "every sample is reached this close to home"
    );
    assert!(output.records.iter().all(|r| r.stable), "and stable");
    let turn = Rotation3::from_axis_angle(&Vector3::z_axis(), 120f64.to_radians());
    let mut worst = 0.0_f64;
    for (q, p) in &by_q {
        let rotated_q: Vec<i64> = (0..6).map(|i| q[(i + 4) % 6]).collect();
        worst = worst.max((turn * p - by_q[&rotated_q]).norm());
    }
    // The solver's tolerance is 1 um on the leg tips: the poses agree to a few um.
    assert!(worst < 1e-5, "worst mismatch {worst} m");
    // The cloud is not trivially symmetric: it does move off the axis.
    let spread = by_q.values().map(|p| p.xy().norm()).fold(0.0, f64::max);
    assert!(spread > 3e-3, "{spread}");
}

/// The defect the walk from home fixes: the serpentine walk's warm starts left the natural
/// branch of the gripper PCR (strains of 14 % within +-1.5 mm, the end effector collapsed
/// to z = 19 mm). Walking from home with the branch check, every pose reached stays
/// upright and within the strain limit.
#[test]
fn the_gripper_stays_on_its_natural_branch() {
    let s = robot("gripper-pcr", 1.5, 3)
        .run(Shard::WHOLE, false, &|_| {})
        .unwrap()
        .summary;
    assert!(s.converged >= 720, "{s:?}");
    assert!(s.max_strain < 0.025, "{}", s.max_strain);
    let lowest_mm = s
        .voxels
        .keys()
        .map(|k| f64::from(k[2]) * s.fine_edge_m * 1e3);
    let lowest_mm = lowest_mm.fold(f64::INFINITY, f64::min);
    assert!(lowest_mm > 30.0, "{lowest_mm} mm");
}

/// Block 0 of the gripper's 8^6 sweep crosses a fold of its branch: solved from its
/// neighbour, sample 2560 (q = (-5, -5, -5, 2.14, -5, -5) mm) lands on an equilibrium
/// that is not stable with the actuators held (twisted 16.8 deg), the line from home on a
/// stable one (20.2 deg). The walk keeps the stable one, so every pose of the block is
/// stable.
#[test]
fn a_step_that_lands_on_an_unstable_equilibrium_keeps_the_stable_one_from_home() {
    let params = config_params("gripper-pcr");
    let spec = SweepSpec::new("gripper-pcr", Robot::new(params).unwrap(), 8);
    let block_0 = Shard {
        index: 0,
        count: 64,
    };
    let output = spec.run(block_0, true, &|_| {}).unwrap();
    assert_eq!(output.records.len(), 4096);
    let across_the_fold = output.records.iter().find(|r| r.sample == 2560).unwrap();
    assert!(
        matches!(across_the_fold.status, PoseStatus::FromHome { .. }),
        "{:?}",
        across_the_fold.status
    );
    assert!(across_the_fold.stable);
    let twist_deg = across_the_fold.rotation_vector_rad.norm().to_degrees();
    assert!((twist_deg - 20.3).abs() < 0.5, "{twist_deg}");
    assert_eq!(output.summary.unstable, 0);
    assert_eq!(output.summary.converged, 4096);
}

#[test]
fn strain_limited_volumes_lie_within_the_reachable_one_and_shrink_with_the_limit() {
    let spec = prototype(4);
    let s = spec.run(Shard::WHOLE, false, &|_| {}).unwrap().summary;
    assert_eq!(s.poses, 4096);
    let v25 = s.volumes(0.025);
    let v10 = s.volumes(s.max_strain / 2.0);
    assert!(v25.reachable.m3 > 1e-9, "{v25:?}");
    for (limited, reachable) in [
        (v25.strain_limited.m3, v25.reachable.m3),
        (v25.strain_limited.half_edge_m3, v25.reachable.half_edge_m3),
        (
            v25.strain_limited.double_edge_m3,
            v25.reachable.double_edge_m3,
        ),
        (v10.strain_limited.m3, v25.strain_limited.m3),
    ] {
        assert!(limited <= reachable, "{limited} > {reachable}");
    }
    assert!(v10.strain_limited.m3 < v25.reachable.m3);
    assert!(
        s.max_strain > 1e-4 && s.max_strain < 0.02,
        "{}",
        s.max_strain
    );
}

#[test]
fn a_plus_x_tip_load_shifts_the_cloud_to_plus_x() {
    let unloaded = prototype(3)
        .run(Shard::WHOLE, false, &|_| {})
        .unwrap()
        .summary;
    let mut loaded_spec = prototype(3);
    loaded_spec.wrench = Vector6::new(1.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    let loaded = loaded_spec
        .run(Shard::WHOLE, false, &|_| {})
        .unwrap()
        .summary;
    let shift = loaded.centroid_m() - unloaded.centroid_m();
    // 0.91 mm/N of lateral compliance at home (`pcr analyze`, C_f).
    assert!(shift.x > 0.3e-3, "{shift:?}");
    assert!(shift.y.abs() < 0.5 * shift.x, "{shift:?}");
    assert!(loaded.mean_actuator_force_n() > unloaded.mean_actuator_force_n());
}

#[test]
fn three_shards_merge_into_exactly_the_whole_sweep() {
    let spec = prototype(3);
    let limits = [0.025, 0.01];
    let whole = spec.run(Shard::WHOLE, false, &|_| {}).unwrap();
    let whole = Part::of(&spec, &limits, &whole, 0.0);
    assert_eq!(whole.end_block, 9);
    let parts: Vec<Part> = [2, 0, 1]
        .into_iter()
        .map(|index| {
            let output = spec.run(Shard { index, count: 3 }, false, &|_| {}).unwrap();
            let part = Part::of(&spec, &limits, &output, 0.0);
            // Through the part file format.
            serde_json::from_str(&serde_json::to_string(&part).unwrap()).unwrap()
        })
        .collect();
    assert!(parts.iter().all(|p| p.summary.poses == 243));
    let merged = Part::merge(&parts).unwrap();
    assert_eq!(merged, whole);
    // Missing or doubled parts do not merge.
    assert!(Part::merge(&parts[..2]).is_err());
    let doubled = [
        parts[0].clone(),
        parts[1].clone(),
        parts[2].clone(),
        parts[0].clone(),
    ];
    assert!(Part::merge(&doubled).is_err());
}

/// Part files are input: one edited so that its figures no longer add up is refused by
/// name, and sums at their limits saturate instead of overflowing.
#[test]
fn a_part_that_does_not_add_up_is_refused() {
    let spec = prototype(2);
    let limits = [0.025];
    let parts: Vec<Part> = (0..2)
        .map(|index| {
            let output = spec.run(Shard { index, count: 2 }, false, &|_| {}).unwrap();
            Part::of(&spec, &limits, &output, 0.0)
        })
        .collect();
    let whole = Part::merge(&parts).unwrap();
    let edited = |edit: &dyn Fn(&mut Part)| {
        let mut parts = parts.clone();
        edit(&mut parts[1]);
        Part::merge(&parts)
    };
    let inconsistent = |edit: &dyn Fn(&mut Part), what: &str| match edited(edit) {
        Err(MergeError::Inconsistent { index: 1, problem }) => {
            assert!(problem.contains(what), "{problem}")
        }
        other => panic!("{what}: {other:?}"),
    };
    inconsistent(&|p| p.summary.poses += 1, "poses");
    inconsistent(&|p| p.summary.converged -= 1, "poses");
    inconsistent(&|p| p.summary.fine_edge_m *= 2.0, "voxel edge");
    inconsistent(&|p| p.end_block += 100, "not within");
    inconsistent(&|p| p.summary.unstable = u64::MAX, "unstable");
    // The same edge on every part is one sweep's, but not one a sweep takes.
    let mut fine = parts.clone();
    for part in &mut fine {
        part.sweep.voxel_edge_m = 1e-12;
        part.summary.fine_edge_m = 0.5e-12;
    }
    let refused = Part::merge(&fine).unwrap_err();
    assert!(
        refused.to_string().contains("at least 0.001 mm"),
        "{refused}"
    );
    let saturated = edited(&|p| p.summary.force_sum_nn = u128::MAX).unwrap();
    assert_eq!(saturated.summary.force_sum_nn, u128::MAX);
    assert_eq!(saturated.summary.poses, whole.summary.poses);
}

#[test]
fn a_voxel_finer_than_the_solver_tolerance_is_refused() {
    let mut spec = prototype(2);
    for edge_m in [1e-9, 0.0, -1e-3, f64::NAN, f64::INFINITY] {
        spec.voxel_edge_m = edge_m;
        let refused = spec.run(Shard::WHOLE, false, &|_| {});
        assert!(
            matches!(refused, Err(SweepError::VoxelEdge { .. })),
            "{edge_m}: {refused:?}"
        );
    }
    spec.voxel_edge_m = MIN_VOXEL_EDGE_M;
    assert!(spec.run(Shard::WHOLE, false, &|_| {}).is_ok());
}
