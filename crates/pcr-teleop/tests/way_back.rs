//! The way back: a start refused after a stall (a leg jammed short while the others
//! went on, where the model finds no equilibrium) is undone only by the operator holding
//! the deadman, slowly, along the straight line to the last configuration the gate
//! passed and never beyond it; the first measured legs that solve seed the core, braked,
//! and moving on takes a fresh press.

mod common;

use common::{clear, drive, Bench, StewartGough};
use nalgebra::Isometry3;
use pcr_teleop::gate::Rejection;
use pcr_teleop::ik::{ForwardOutcome, IkOutcome, IkStatus, InverseKinetostatics, LEGS};
use pcr_teleop::input::OperatorCommand;
use pcr_teleop::teleop::{Actuator, Event, FaultReason, TeleopState};
use pcr_teleop::{BoardCommand, TickOutput};

/// How far from the configuration it last kept the fake still finds an equilibrium, m.
const FOLD_REACH_M: f64 = 0.4e-3;

/// The default way back speed (0.5 mm/s) over one 25 Hz tick, m.
const WAY_BACK_STEP_M: f64 = 0.5e-3 * 0.04;

/// The fake Stewart-Gough platform with a fold: its forward solves (seed and follow)
/// find the equilibrium only within [`FOLD_REACH_M`] of the configuration last kept
/// (seeded, or a followed step the search kept) and break down beyond, as the
/// Cosserat rods did past the jam of the hour's soak (finding 23); there is no cold
/// homotopy that finds it either.
struct Folded {
    plain: StewartGough,
    kept: [f64; LEGS],
    followed: Option<[f64; LEGS]>,
}

impl Folded {
    fn new() -> Self {
        Self {
            plain: StewartGough::new(),
            kept: [0.0; LEGS],
            followed: None,
        }
    }

    fn within_reach(&self, legs_m: &[f64; LEGS]) -> bool {
        legs_m
            .iter()
            .zip(&self.kept)
            .all(|(q, k)| (q - k).abs() <= FOLD_REACH_M)
    }

    fn broken_down(legs_m: &[f64; LEGS]) -> ForwardOutcome {
        let mut lost = common::NeverConverges.forward(&[1.0; LEGS]);
        lost.status = IkStatus::Failed;
        lost.outcome.status = IkStatus::Failed;
        lost.outcome.q_m = *legs_m;
        lost
    }
}

impl InverseKinetostatics for Folded {
    fn solve(&mut self, target: &Isometry3<f64>) -> IkOutcome {
        self.plain.solve(target)
    }

    fn follow(&mut self, legs_m: &[f64; LEGS]) -> ForwardOutcome {
        if !self.within_reach(legs_m) {
            return Self::broken_down(legs_m);
        }
        self.followed = Some(*legs_m);
        self.plain.follow(legs_m)
    }

    fn keep_accepted(&mut self) {
        if let Some(legs) = self.followed.take() {
            self.kept = legs;
        }
    }

    fn forward(&mut self, legs_m: &[f64; LEGS]) -> ForwardOutcome {
        if !self.within_reach(legs_m) {
            return Self::broken_down(legs_m);
        }
        self.kept = *legs_m;
        self.plain.forward(legs_m)
    }
}

/// A bench that drove 0.8 mm along x, then had leg 1 jam `short_m` short of its
/// setpoint: the tracking fault, cleared, and the start refused where the legs stand.
/// Returns the bench and the legs last commanded (the last the gate passed).
fn jammed(short_m: f64) -> (Bench<Folded>, [f64; LEGS]) {
    let mut bench = Bench::new(Folded::new());
    bench.connect();
    for _ in 0..20 {
        let out = bench.tick(drive([0.001, 0.0, 0.0, 0.0, 0.0, 0.0]));
        assert_eq!(out.state, TeleopState::Engaged);
    }
    let Some(driven) = bench.last else {
        panic!("the drive sent setpoints");
    };
    let gated = driven.legs_m;
    bench.leg0_offset_m = -short_m;
    let mut latched = None;
    for _ in 0..5 {
        let out = bench.tick(drive([0.0; 6]));
        latched = latched.or(out.events.iter().find_map(|e| match e {
            Event::FaultLatched(reason) => Some(*reason),
            _ => None,
        }));
    }
    assert!(
        matches!(
            latched,
            Some(FaultReason::TrackingError {
                actuator: Actuator::Leg(0),
                ..
            })
        ),
        "{latched:?}"
    );
    let mut refused = false;
    for _ in 0..3 {
        let out = bench.tick(clear());
        refused |= out.events.iter().any(|e| {
            matches!(
                e,
                Event::StartRefused(Rejection::NotConverged(IkStatus::Failed))
            )
        });
    }
    assert!(refused, "the measured legs are past the fold");
    bench.tick(OperatorCommand::stop());
    (bench, gated)
}

/// Ticks with the deadman held (no motion) until the core seeds or `ticks` pass; the
/// outputs.
fn hold_deadman(bench: &mut Bench<Folded>, ticks: usize) -> Vec<TickOutput> {
    let mut outs = Vec::new();
    for _ in 0..ticks {
        let out = bench.tick(drive([0.0; 6]));
        let seeded = out.events.contains(&Event::Seeded);
        outs.push(out);
        if seeded {
            break;
        }
    }
    outs
}

fn way_back_start(outs: &[TickOutput]) -> Option<([f64; LEGS], [f64; LEGS])> {
    outs.iter().flat_map(|o| &o.events).find_map(|e| match e {
        Event::WayBackStarted {
            from_legs_m,
            to_legs_m,
        } => Some((*from_legs_m, *to_legs_m)),
        _ => None,
    })
}

fn driven(outs: &[TickOutput]) -> Vec<[f64; LEGS]> {
    outs.iter()
        .filter_map(|o| o.setpoints().map(|s| s.legs_m))
        .collect()
}

fn farthest(a: &[f64; LEGS], b: &[f64; LEGS]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// Where `legs` lies on the line from `from` to `to` (0 at `from`, 1 at `to`), and its
/// farthest distance off the line, m.
fn on_line(legs: &[f64; LEGS], from: &[f64; LEGS], to: &[f64; LEGS]) -> (f64, f64) {
    let d: Vec<f64> = from.iter().zip(to).map(|(f, t)| t - f).collect();
    let norm2: f64 = d.iter().map(|x| x * x).sum();
    let t = legs
        .iter()
        .zip(from)
        .zip(&d)
        .map(|((q, f), di)| (q - f) * di)
        .sum::<f64>()
        / norm2;
    let off = legs
        .iter()
        .zip(from)
        .zip(&d)
        .map(|((q, f), di)| (q - f - t * di).abs())
        .fold(0.0, f64::max);
    (t, off)
}

#[test]
fn a_refused_start_is_undone_along_the_line_to_the_last_gated_legs_while_the_deadman_is_held() {
    let (mut bench, gated) = jammed(1.2e-3);
    bench.leg0_offset_m = 0.0; // the jam is gone; the model still cannot place the robot
    let stood = bench.plant_legs_m;
    let out = bench.tick(OperatorCommand::stop());
    assert_eq!(out.state, TeleopState::Starting);
    assert!(out.way_back_offered);
    assert_eq!(out.board, Some(BoardCommand::Brake));

    let outs = hold_deadman(&mut bench, 200);
    let (from, to) = way_back_start(&outs).expect("the press starts a way back");
    assert_eq!((from, to), (stood, gated));
    assert_eq!(outs[0].state, TeleopState::WayBack);
    let seeded = &outs[outs.len() - 1];
    assert!(seeded.events.contains(&Event::Seeded), "it comes back");
    assert_eq!(seeded.state, TeleopState::Idle);
    assert_eq!(
        seeded.board,
        Some(BoardCommand::Brake),
        "braked where seeded"
    );

    let legs = driven(&outs);
    let mut previous = from;
    let mut reached = 0.0;
    for q in &legs {
        let (t, off) = on_line(q, &from, &to);
        assert!(off < 1e-12, "on the line: {off}");
        assert!((reached..=1.0).contains(&t), "onwards, never beyond: {t}");
        assert!(farthest(q, &previous) <= WAY_BACK_STEP_M + 1e-12, "slow");
        previous = *q;
        reached = t;
    }
    // Seeded as soon as the measured legs solve: within the fold's reach of the end,
    // not at it.
    let left = farthest(&bench.plant_legs_m, &gated);
    assert!(left <= FOLD_REACH_M && left > FOLD_REACH_M - 2.0 * WAY_BACK_STEP_M);
    assert_eq!(legs.len(), 40, "0.8 mm at 20 um a tick");

    // Moving on takes a fresh press: the held deadman does not engage.
    let out = common::assert_only_a_fresh_press_engages(&mut bench);
    assert!(out.setpoints().is_some());
}

#[test]
fn releasing_the_deadman_brakes_a_way_back_at_once_and_a_new_press_goes_on_from_the_legs() {
    let (mut bench, gated) = jammed(1.2e-3);
    bench.leg0_offset_m = 0.0;
    let outs = hold_deadman(&mut bench, 10);
    assert_eq!(driven(&outs).len(), 10);
    let out = bench.tick(OperatorCommand::stop());
    assert_eq!(out.state, TeleopState::Starting);
    assert_eq!(out.board, Some(BoardCommand::Brake));
    assert!(out.way_back_offered);
    let stood = bench.plant_legs_m;
    for _ in 0..10 {
        bench.tick(OperatorCommand::stop());
    }
    assert_eq!(bench.plant_legs_m, stood, "nothing moves released");
    let outs = hold_deadman(&mut bench, 200);
    assert_eq!(way_back_start(&outs), Some((stood, gated)));
    assert!(outs[outs.len() - 1].events.contains(&Event::Seeded));
    assert_eq!(
        driven(&outs).len() + 10,
        40,
        "the same line, in two presses"
    );
}

#[test]
fn a_leg_still_jammed_on_the_way_back_is_a_tracking_fault() {
    let (mut bench, _) = jammed(1.2e-3);
    let outs = hold_deadman(&mut bench, 10);
    let latched = outs.iter().flat_map(|o| &o.events).find_map(|e| match e {
        Event::FaultLatched(reason) => Some(*reason),
        _ => None,
    });
    assert!(
        matches!(latched, Some(FaultReason::TrackingError { .. })),
        "{latched:?}"
    );
    assert_eq!(outs[outs.len() - 1].board, Some(BoardCommand::Brake));
}

#[test]
fn no_way_back_is_offered_farther_than_its_limit_or_to_a_configuration_never_gated() {
    // 2 mm short: beyond way_back_max_mm (1.5).
    let (mut bench, _) = jammed(2.0e-3);
    bench.leg0_offset_m = 0.0;
    let outs = hold_deadman(&mut bench, 20);
    assert!(outs.iter().all(|o| !o.way_back_offered));
    assert!(outs.iter().all(|o| o.state == TeleopState::Starting));
    assert!(driven(&outs).is_empty(), "nothing moves");

    // Power-on with the legs where the model finds nothing: there is no gated
    // configuration to go back to.
    let mut bench = Bench::new(Folded::new());
    bench.plant_legs_m[2] = 1e-3;
    bench.connect_resting();
    let outs = hold_deadman(&mut bench, 20);
    assert!(outs.iter().all(|o| o.state == TeleopState::Starting));
    assert!(driven(&outs).is_empty(), "nothing moves");
}
