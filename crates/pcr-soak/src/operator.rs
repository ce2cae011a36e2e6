//! A seeded random operator at a fixed period, sans-IO: each call to
//! [`Operator::step`] is one period of the stylus (50 Hz in the driver) and says
//! whether to open or close the connection, what sample to send and what the operator
//! did. Its decisions depend only on the seed and the step count, never on time or on
//! the daemon, so a seed replays the same operator.
//!
//! What it does, like a surgeon on a Geomagic-style stylus with the shipped pose-stream
//! mapping (button 0 opens jaw 1 while clutched and clears a fault while released,
//! button 1 closes jaw 1): holds the clutch for a random while and lets it go for a
//! random while; moves the stylus all the time (a bounded random walk, within
//! [`TRANSLATION_BOUND_M`] of its start and [`ROTATION_BOUND_RAD`] of its start
//! orientation), clutched or not; works the jaw buttons while clutched; presses clear
//! once shortly after each release; and now and then loses the device (closes the
//! connection, clutch state kept, and reconnects after a random pause).

use nalgebra::{UnitQuaternion, Vector3};
use rand::{RngExt, SeedableRng};
use rand_xorshift::XorShiftRng;
use serde_json::json;

use crate::logs::OperatorAction;

/// The operator's period, s (50 Hz).
pub const PERIOD_S: f64 = 0.02;
/// Furthest the stylus tip strays from its start on each axis, m (device space).
pub const TRANSLATION_BOUND_M: f64 = 0.010;
/// Largest rotation of the stylus about each axis from its start, rad (about 8.6 deg).
pub const ROTATION_BOUND_RAD: f64 = 0.15;
/// Fastest stylus motion, m/s and rad/s.
const MAX_SPEED_M_S: f64 = 0.02;
const MAX_RATE_RAD_S: f64 = 0.3;
/// Chance that a phase (clutch held or released) ends in a device loss.
const DEVICE_LOSS_CHANCE: f64 = 0.12;
/// Chance per step, while clutched and no button is held, to start a jaw press.
const JAW_PRESS_CHANCE: f64 = 0.01;
/// Steps a clear press is held.
const CLEAR_PRESS_STEPS: u32 = 5;

/// One pose sample to send (the driver adds its own `t_s`).
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// Stylus position, device frame, m.
    pub position_m: [f64; 3],
    /// Stylus orientation.
    pub orientation: UnitQuaternion<f64>,
    /// Clutch held.
    pub clutch: bool,
    /// Buttons 0 and 1.
    pub buttons: [bool; 2],
}

impl Sample {
    /// The sample as one line of the pose stream (`t_s` the sender's clock), newline
    /// included.
    pub fn to_line(&self, t_s: f64) -> String {
        let q = self.orientation.quaternion();
        let line = json!({
            "t_s": t_s,
            "position_m": self.position_m,
            "orientation_xyzw": [q.i, q.j, q.k, q.w],
            "clutch": self.clutch,
            "buttons": self.buttons,
        });
        format!("{line}\n")
    }
}

/// What the connection should do this step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Link {
    /// Be open (open it if it is not).
    Open,
    /// Be closed (close it if it is open): the device is lost.
    Closed,
}

/// One step of the operator.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// Whether the connection should be open.
    pub link: Link,
    /// The sample to send while the connection is open.
    pub sample: Sample,
    /// What the operator did this step (clutch and button changes); the connection's
    /// changes are logged by whoever opens and closes it.
    pub actions: Vec<OperatorAction>,
}

/// The seeded random operator.
pub struct Operator {
    rng: XorShiftRng,
    clutch: bool,
    /// Steps left in the present clutch phase.
    phase_left: u32,
    /// Steps left of a device loss (0: connected).
    lost_left: u32,
    buttons: [bool; 2],
    /// Steps left of the present button press.
    press_left: u32,
    /// Steps after the last release at which to press clear.
    clear_in: Option<u32>,
    position_m: Vector3<f64>,
    velocity_m_s: Vector3<f64>,
    rotation_rad: Vector3<f64>,
    rate_rad_s: Vector3<f64>,
}

impl Operator {
    /// An operator whose every decision follows from `seed`; it starts released, for
    /// 2 to 8 s (the daemon's start-up).
    pub fn new(seed: u64) -> Self {
        let mut rng = XorShiftRng::seed_from_u64(seed ^ 0x6f70_6572_6174_6f72);
        let phase_left = steps(rng.random_range(2.0..8.0));
        Self {
            rng,
            clutch: false,
            phase_left,
            lost_left: 0,
            buttons: [false; 2],
            press_left: 0,
            clear_in: None,
            position_m: Vector3::zeros(),
            velocity_m_s: Vector3::zeros(),
            rotation_rad: Vector3::zeros(),
            rate_rad_s: Vector3::zeros(),
        }
    }

    /// Advances one period.
    pub fn step(&mut self) -> Step {
        let mut actions = Vec::new();
        self.walk();
        if self.lost_left > 0 {
            self.lost_left -= 1;
        } else {
            self.run_phase(&mut actions);
            self.work_buttons(&mut actions);
        }
        let link = if self.lost_left > 0 {
            Link::Closed
        } else {
            Link::Open
        };
        Step {
            link,
            sample: self.sample(),
            actions,
        }
    }

    fn sample(&self) -> Sample {
        Sample {
            position_m: self.position_m.into(),
            orientation: UnitQuaternion::from_scaled_axis(self.rotation_rad),
            clutch: self.clutch,
            buttons: self.buttons,
        }
    }

    /// The stylus moves whether clutched or not: a random walk of its velocity,
    /// reflected at the bounds.
    fn walk(&mut self) {
        for axis in 0..3 {
            let dv = self.rng.random_range(-1.0..1.0) * MAX_SPEED_M_S * 0.2;
            let dw = self.rng.random_range(-1.0..1.0) * MAX_RATE_RAD_S * 0.2;
            self.velocity_m_s[axis] =
                (self.velocity_m_s[axis] + dv).clamp(-MAX_SPEED_M_S, MAX_SPEED_M_S);
            self.rate_rad_s[axis] =
                (self.rate_rad_s[axis] + dw).clamp(-MAX_RATE_RAD_S, MAX_RATE_RAD_S);
            reflect(
                &mut self.position_m[axis],
                &mut self.velocity_m_s[axis],
                TRANSLATION_BOUND_M,
            );
            reflect(
                &mut self.rotation_rad[axis],
                &mut self.rate_rad_s[axis],
                ROTATION_BOUND_RAD,
            );
        }
    }

    /// Counts down the clutch phase; at its end the clutch changes, or the device is
    /// lost (the clutch kept as it is).
    fn run_phase(&mut self, actions: &mut Vec<OperatorAction>) {
        if self.phase_left > 0 {
            self.phase_left -= 1;
            return;
        }
        if self.rng.random_bool(DEVICE_LOSS_CHANCE) {
            self.lost_left = steps(self.rng.random_range(0.5..4.0));
            self.phase_left = steps(self.rng.random_range(0.5..3.0));
            return;
        }
        self.clutch = !self.clutch;
        if self.clutch {
            actions.push(OperatorAction::ClutchPressed);
            self.phase_left = steps(self.rng.random_range(1.0..6.0));
            self.clear_in = None;
        } else {
            actions.push(OperatorAction::ClutchReleased);
            let long = self.rng.random_bool(0.1);
            let held = if long { 8.0..15.0 } else { 1.0..8.0 };
            self.phase_left = steps(self.rng.random_range(held));
            self.clear_in = Some(steps(self.rng.random_range(0.3..1.5)));
        }
        self.release_buttons(actions);
    }

    /// Jaw presses while clutched; one clear press after each release.
    fn work_buttons(&mut self, actions: &mut Vec<OperatorAction>) {
        if self.press_left > 0 {
            self.press_left -= 1;
            if self.press_left == 0 {
                self.release_buttons(actions);
            }
            return;
        }
        if self.clutch {
            if self.rng.random_bool(JAW_PRESS_CHANCE) {
                let index = usize::from(self.rng.random_bool(0.5));
                let held = steps(self.rng.random_range(0.2..1.5));
                self.press(index, held, actions);
            }
        } else if let Some(left) = self.clear_in {
            if left == 0 {
                self.clear_in = None;
                self.press(0, CLEAR_PRESS_STEPS, actions);
            } else {
                self.clear_in = Some(left - 1);
            }
        }
    }

    fn press(&mut self, index: usize, for_steps: u32, actions: &mut Vec<OperatorAction>) {
        self.buttons[index] = true;
        self.press_left = for_steps.max(1);
        actions.push(OperatorAction::Button {
            index,
            pressed: true,
        });
    }

    fn release_buttons(&mut self, actions: &mut Vec<OperatorAction>) {
        self.press_left = 0;
        for (index, held) in self.buttons.iter_mut().enumerate() {
            if *held {
                *held = false;
                actions.push(OperatorAction::Button {
                    index,
                    pressed: false,
                });
            }
        }
    }
}

/// Whole operator steps in `seconds` (at least one).
fn steps(seconds: f64) -> u32 {
    ((seconds / PERIOD_S).round() as u32).max(1)
}

/// Integrates one period of `rate` into `value`, reflecting both at `±bound`.
fn reflect(value: &mut f64, rate: &mut f64, bound: f64) {
    *value += *rate * PERIOD_S;
    if value.abs() > bound {
        *value = value.clamp(-bound, bound);
        *rate = -*rate;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(seed: u64, n: usize) -> Vec<Step> {
        let mut operator = Operator::new(seed);
        (0..n).map(|_| operator.step()).collect()
    }

    #[test]
    fn a_seed_replays_the_same_operator_and_another_seed_does_not() {
        assert_eq!(run(7, 5000), run(7, 5000));
        assert_ne!(run(7, 5000), run(8, 5000));
    }

    #[test]
    fn the_stylus_stays_within_its_bounds_and_the_quaternion_is_unit() {
        for step in run(3, 20_000) {
            let s = &step.sample;
            assert!(s.position_m.iter().all(|x| x.abs() <= TRANSLATION_BOUND_M));
            assert!(s.orientation.angle() <= ROTATION_BOUND_RAD * 3f64.sqrt() + 1e-12);
            let line: serde_json::Value = serde_json::from_str(&s.to_line(1.5)).unwrap();
            let q: Vec<f64> = serde_json::from_value(line["orientation_xyzw"].clone()).unwrap();
            let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
            assert!((norm - 1.0).abs() < 1e-9);
        }
    }

    #[test]
    fn ten_minutes_have_engagements_jaw_presses_clears_and_device_losses() {
        let steps = run(11, 30_000);
        let count = |f: &dyn Fn(&OperatorAction) -> bool| {
            steps
                .iter()
                .flat_map(|s| &s.actions)
                .filter(|a| f(a))
                .count()
        };
        let presses = count(&|a| *a == OperatorAction::ClutchPressed);
        let jaw_1 = count(&|a| {
            *a == OperatorAction::Button {
                index: 1,
                pressed: true,
            }
        });
        let button_0 = count(&|a| {
            *a == OperatorAction::Button {
                index: 0,
                pressed: true,
            }
        });
        let losses = steps
            .windows(2)
            .filter(|w| w[0].link == Link::Open && w[1].link == Link::Closed)
            .count();
        assert!(presses > 20, "{presses} engagements");
        assert!(jaw_1 > 5 && button_0 > presses, "{jaw_1} {button_0}");
        assert!(losses > 5, "{losses} device losses");
        // Buttons are only ever held while clutched, except the short clear press.
        for s in &steps {
            if s.sample.buttons[1] {
                assert!(s.sample.clutch);
            }
        }
    }
}
