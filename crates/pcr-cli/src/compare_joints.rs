//! `pcr compare-joints`: what the joint model changes (seed Sec. 3.8.4, Tables 3.7-3.8).
//!
//! The gripper's tubes are epoxied at both ends, so its model has torsional (fixed)
//! joints; the seed's earlier prototype had torsionless shaft collars, and its efficient
//! solver assumed them. For a set of poses like the seed's accuracy set (neutral,
//! translations, tilts, combined, twists), the actuation is solved with the robot's own
//! joints (`F_gw`), then the end-effector pose those actuations give with the other
//! joint model (`F_qw`, torsionless at both ends, or fixed when the robot's are
//! torsionless): the difference is the error a lab would see from using the wrong model
//! open loop.

use std::io::Write;
use std::path::PathBuf;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use pcr_model::scenario::{cold_forward, cold_inverse};
use pcr_model::{body_twist, Formulation, JointKind, Robot, RobotParams, Solver, SolverOptions};
use serde::Serialize;

use crate::{CliError, Outcome};

/// Arguments of `pcr compare-joints`.
#[derive(Debug, clap::Args)]
pub struct CompareJointsArgs {
    /// Robot configuration file (config/*.toml).
    #[arg(long)]
    pub config: PathBuf,
    /// Scale of the pose set (1: translations up to 4 mm and tilts up to 10 deg per
    /// 42 mm of robot length, twists up to 30 deg), in (0, 2].
    #[arg(long, default_value_t = 1.0)]
    pub scale: f64,
    /// Print one JSON object (SI units) as the last line instead of the table.
    #[arg(long)]
    pub json: bool,
}

/// One pose of the set and what the other model makes of its actuation.
#[derive(Debug, Serialize)]
struct PoseComparison {
    kind: &'static str,
    /// The target, `x,y,z` m and a rotation vector rad.
    target: [f64; 6],
    /// Actuation from the robot's own joint model, m.
    q_m: Vec<f64>,
    /// Largest tube strain at the target (own model).
    max_strain: f64,
    /// Where the other model puts the end effector: distance from the target, m.
    position_difference_m: f64,
    /// And the rotation between them, rad.
    angle_difference_rad: f64,
}

/// Mean, maximum, minimum and standard deviation, as the seed's tables give them.
#[derive(Debug, Serialize)]
struct Statistics {
    mean: f64,
    max: f64,
    min: f64,
    std_dev: f64,
}

#[derive(Debug, Serialize)]
struct CompareJointsReport {
    robot: String,
    own_joints: &'static str,
    other_joints: &'static str,
    poses: Vec<PoseComparison>,
    /// Poses whose inverse or forward solve did not converge (by kind and target).
    not_solved: Vec<String>,
    position_m: Option<Statistics>,
    angle_rad: Option<Statistics>,
}

/// Runs `pcr compare-joints`.
pub fn run(args: &CompareJointsArgs) -> Result<Outcome, CliError> {
    if !(args.scale > 0.0 && args.scale <= 2.0) {
        return Err(CliError::Usage("--scale: a number in (0, 2]".into()));
    }
    let config = pcr_config::load(&args.config)?;
    let own = config.robot.params;
    let report = compare(&config.robot.name, &own, args.scale)?;
    crate::print_report(args.json, &report, print_table)?;
    Ok(match report.not_solved.is_empty() {
        true => Outcome::Success,
        false => Outcome::Unsuccessful,
    })
}

/// The same robot with the other joint model at both ends, and the two models' names.
fn other_joints(own: &RobotParams) -> (RobotParams, &'static str, &'static str) {
    let torsionless =
        own.proximal_joint != JointKind::Fixed && own.distal_joint != JointKind::Fixed;
    let mut other = own.clone();
    let (kind, own_name, other_name) = match torsionless {
        true => (JointKind::Fixed, "torsionless", "torsional (fixed)"),
        false => (JointKind::Torsionless, "torsional (fixed)", "torsionless"),
    };
    other.proximal_joint = kind;
    other.distal_joint = kind;
    (other, own_name, other_name)
}

fn compare(name: &str, own: &RobotParams, scale: f64) -> Result<CompareJointsReport, CliError> {
    let (other, own_joints, other_joints) = other_joints(own);
    let model = |p: &RobotParams| Robot::new(p.clone()).map_err(|e| CliError::Usage(e.to_string()));
    let (own_robot, other_robot) = (model(own)?, model(&other)?);
    let mut inverse = Solver::new(
        own_robot.clone(),
        Formulation::InverseGW,
        SolverOptions::default(),
    );
    let mut forward = Solver::new(
        other_robot.clone(),
        Formulation::ForwardQW,
        SolverOptions::default(),
    );
    let length_m = own.nominal_length_m;
    let (home, _) = cold_inverse(&mut inverse, Isometry3::translation(0.0, 0.0, length_m))
        .map_err(|e| CliError::Usage(format!("the robot's home does not solve: {:?}", e.kind)))?;
    let home_pose = forward_home(&own_robot)?;
    let mut poses = Vec::new();
    let mut not_solved = Vec::new();
    for (kind, offset) in pose_set(length_m, scale) {
        let target = home_pose * offset;
        let mut state = home.clone();
        state.pose = target;
        let solved = inverse.solve(&mut state).is_ok() || {
            match cold_inverse(&mut inverse, target) {
                Ok((s, _)) => {
                    state = s;
                    true
                }
                Err(_) => false,
            }
        };
        let mut moved = state.clone();
        let forward_ok = solved && {
            moved.wrench = nalgebra::Vector6::zeros();
            forward.solve(&mut moved).is_ok()
                || match forward.solve_cold(&moved) {
                    Ok((s, _)) => {
                        moved = s;
                        true
                    }
                    Err(_) => false,
                }
        };
        let v = pose_vector(&target);
        if !forward_ok {
            not_solved.push(format!("{kind} {v:?}"));
            continue;
        }
        let twist = body_twist(&target, &moved.pose);
        poses.push(PoseComparison {
            kind,
            target: v,
            q_m: state.legs.iter().map(|l| l.q_m).collect(),
            max_strain: own_robot.strains(&state).into_iter().fold(0.0, f64::max),
            position_difference_m: (moved.pose.translation.vector - target.translation.vector)
                .norm(),
            angle_difference_rad: twist.fixed_rows::<3>(3).norm(),
        });
    }
    Ok(CompareJointsReport {
        robot: name.to_string(),
        own_joints,
        other_joints,
        position_m: statistics(poses.iter().map(|p| p.position_difference_m)),
        angle_rad: statistics(poses.iter().map(|p| p.angle_difference_rad)),
        poses,
        not_solved,
    })
}

/// The end-effector pose at home (every leg at q = 0, no load).
fn forward_home(robot: &Robot) -> Result<Isometry3<f64>, CliError> {
    cold_forward(robot, &vec![0.0; robot.leg_count()])
        .map(|(s, _)| s.pose)
        .map_err(|e| CliError::Usage(format!("the robot's home does not solve: {:?}", e.kind)))
}

/// 42 poses relative to home, as the seed's accuracy set is made up (Sec. 3.8.4): 2
/// neutral, 14 translations, 12 tilts, 8 combined, 6 twists about z. Lengths scale with the
/// robot (given per 42 mm, the gripper's), angles only with `scale`.
fn pose_set(length_m: f64, scale: f64) -> Vec<(&'static str, Isometry3<f64>)> {
    let mm = length_m / 0.042 * scale * 1e-3;
    let deg = scale * std::f64::consts::PI / 180.0;
    let at = |p: [f64; 3], r: [f64; 3]| {
        Isometry3::from_parts(
            Translation3::new(p[0] * mm, p[1] * mm, p[2] * mm),
            UnitQuaternion::from_scaled_axis(Vector3::from(r) * deg),
        )
    };
    let mut set = vec![("neutral", at([0.0; 3], [0.0; 3]))];
    for d in [2.0, 4.0, -2.0, -4.0] {
        set.push(("translation", at([d, 0.0, 0.0], [0.0; 3])));
        set.push(("translation", at([0.0, d, 0.0], [0.0; 3])));
    }
    for d in [1.0, 2.0, -1.0, -2.0] {
        set.push(("translation", at([0.0, 0.0, d], [0.0; 3])));
    }
    for d in [2.0, -2.0] {
        set.push(("translation", at([d, d, 0.0], [0.0; 3])));
    }
    for a in [5.0, 10.0, -5.0, -10.0] {
        set.push(("tilt", at([0.0; 3], [a, 0.0, 0.0])));
        set.push(("tilt", at([0.0; 3], [0.0, a, 0.0])));
    }
    for a in [5.0, -5.0] {
        set.push(("tilt", at([0.0; 3], [a, a, 0.0])));
        set.push(("tilt", at([0.0; 3], [a, -a, 0.0])));
    }
    for s in [1.0, -1.0] {
        for (p, r) in [
            ([3.0, 0.0, 0.0], [0.0, 8.0, 0.0]),
            ([0.0, 3.0, 0.0], [-8.0, 0.0, 0.0]),
        ] {
            set.push(("combined", at(p.map(|v| v * s), r.map(|v| v * s))));
            set.push(("combined", at(p.map(|v| v * s), r.map(|v| -v * s))));
        }
    }
    for a in [10.0, 20.0, 30.0, -10.0, -20.0, -30.0] {
        set.push(("twist", at([0.0; 3], [0.0, 0.0, a])));
    }
    set.push(("neutral", at([0.0; 3], [0.0; 3])));
    set
}

fn pose_vector(pose: &Isometry3<f64>) -> [f64; 6] {
    let p = pose.translation.vector;
    let r = pose.rotation.scaled_axis();
    [p.x, p.y, p.z, r.x, r.y, r.z]
}

fn statistics(values: impl Iterator<Item = f64>) -> Option<Statistics> {
    let v: Vec<f64> = values.collect();
    if v.is_empty() {
        return None;
    }
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let variance = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
    Some(Statistics {
        mean,
        max: v.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        min: v.iter().copied().fold(f64::INFINITY, f64::min),
        std_dev: variance.sqrt(),
    })
}

fn print_table(out: &mut impl Write, r: &CompareJointsReport) -> std::io::Result<()> {
    writeln!(
        out,
        "{}: actuation from the {} model, pose from the {} model ({} poses)",
        r.robot,
        r.own_joints,
        r.other_joints,
        r.poses.len()
    )?;
    writeln!(
        out,
        "  kind          position [mm]   angle [deg]   max strain"
    )?;
    for p in &r.poses {
        writeln!(
            out,
            "  {:<12} {:>14.3} {:>13.3} {:>12.4}",
            p.kind,
            p.position_difference_m * 1e3,
            p.angle_difference_rad.to_degrees(),
            p.max_strain
        )?;
    }
    if let (Some(pos), Some(ang)) = (&r.position_m, &r.angle_rad) {
        for (name, p, a) in [
            ("mean", pos.mean, ang.mean),
            ("max", pos.max, ang.max),
            ("min", pos.min, ang.min),
            ("std dev", pos.std_dev, ang.std_dev),
        ] {
            writeln!(
                out,
                "  {name:<12} {:>14.3} {:>13.3}",
                p * 1e3,
                a.to_degrees()
            )?;
        }
    }
    for missing in &r.not_solved {
        writeln!(out, "  not solved: {missing}")?;
    }
    Ok(())
}
