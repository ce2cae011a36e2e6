//! The wiring check: each leg in turn, then each jaw's two cables together, is stepped a
//! little from where it stands while every other actuator is switched off, and the pots
//! say whether the intended rod moved, in the intended direction, and no other.
//!
//! A jaw's cables are stepped in opposition (one paid out as the other is pulled in), as
//! the capstan between them needs: pulling one cable against its braked partner would
//! only tension the Kevlar. Every position here is in the board's micrometres (from each
//! actuator's calibration zero), as the board's SETPOINTS and TELEMETRY carry them.
//!
//! [`plan`] picks the steps, [`ramp`] their targets over time, [`judge`] turns a step's
//! readings into a [`StepVerdict`], and [`explain`] says each finding in words with the
//! `[[board.actuators]]` key to change.

use serde::Serialize;

use crate::{actuator_name, ACTUATORS, LEGS};

/// One move of the check: the actuators stepped together and by how much, um (a leg
/// alone, or a jaw's cable pair in opposition).
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Step {
    /// (actuator, step from where it stood, um).
    pub moves: Vec<(usize, i32)>,
}

impl Step {
    /// The actuators this step moves, as the operator reads them: "leg 2", "cables 1 and 2".
    pub fn name(&self) -> String {
        match self.moves.as_slice() {
            [(a, _), (b, _)] if *a >= LEGS => {
                format!("cables {} and {}", a - LEGS + 1, b - LEGS + 1)
            }
            moves => moves
                .iter()
                .map(|(i, _)| actuator_name(*i))
                .collect::<Vec<_>>()
                .join(", "),
        }
    }

    /// True if the step moves actuator `i`.
    pub fn moves(&self, i: usize) -> bool {
        self.moves.iter().any(|(k, _)| *k == i)
    }
}

/// The check's steps for the actuators in `selected` (a cable selects its jaw's pair),
/// legs first: each by `step_um` from `measured_um` toward the middle of its stroke
/// `[0, stroke_um]`; a cable pair's second cable the opposite way of its first.
pub fn plan(selected: &[usize], measured_um: &[i32], stroke_um: &[i32], step_um: i32) -> Vec<Step> {
    let toward_middle = |i: usize| match measured_um[i] <= stroke_um[i] / 2 {
        true => step_um,
        false => -step_um,
    };
    let mut steps: Vec<Step> = (0..LEGS)
        .filter(|i| selected.contains(i))
        .map(|i| Step {
            moves: vec![(i, toward_middle(i))],
        })
        .collect();
    for first in (LEGS..ACTUATORS.min(measured_um.len())).step_by(2) {
        let second = first + 1;
        if second < measured_um.len() && (selected.contains(&first) || selected.contains(&second)) {
            let d = toward_middle(first);
            steps.push(Step {
                moves: vec![(first, d), (second, -d)],
            });
        }
    }
    steps
}

/// The target at `elapsed_s` into a move of `delta_um` from `from_um` at `speed_um_s`.
pub fn ramp(from_um: i32, delta_um: i32, speed_um_s: f64, elapsed_s: f64) -> i32 {
    let travelled = speed_um_s * elapsed_s.max(0.0);
    if travelled.is_nan() || travelled <= 0.0 {
        return from_um; // not started, or no usable speed (NaN, negative)
    }
    let travelled = travelled.min(f64::from(delta_um.unsigned_abs()));
    // |travelled| <= |delta_um|, an i32: the cast is exact after rounding.
    from_um + (f64::from(delta_um.signum()) * travelled).round() as i32
}

/// What the pots and the board showed for one step.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Observation {
    /// Every actuator's position after the step minus before it, um.
    pub moved_um: Vec<i32>,
    /// Actuators the board reported stalled (driven, not moving).
    pub stalled: Vec<usize>,
}

/// The verdict on one stepped actuator.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(tag = "verdict", rename_all = "snake_case")]
pub enum Finding {
    /// Its own pot moved the way it was stepped.
    Correct {
        /// How far, um.
        moved_um: i32,
    },
    /// Its own pot moved the other way: the motor's polarity is reversed.
    Reversed {
        /// How far, um.
        moved_um: i32,
    },
    /// Its own pot stayed still and another actuator's moved: motors or pots swapped.
    MovesAnother {
        /// The actuator whose pot moved.
        other: usize,
        /// How far, um.
        moved_um: i32,
    },
    /// Nothing moved.
    NoMotion {
        /// The board saw a stall on it (driven at its stall duty without moving).
        stalled: bool,
    },
}

/// The verdicts on one step.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct StepVerdict {
    /// Per stepped actuator, in the step's order.
    pub findings: Vec<(usize, Finding)>,
    /// Actuators not stepped whose pots moved, and how far, um (none of them explained
    /// by a [`Finding::MovesAnother`]).
    pub uncommanded: Vec<(usize, i32)>,
}

impl StepVerdict {
    /// True if every stepped actuator moved as stepped and nothing else did.
    pub fn is_correct(&self) -> bool {
        self.uncommanded.is_empty()
            && self
                .findings
                .iter()
                .all(|(_, f)| matches!(f, Finding::Correct { .. }))
    }
}

/// Judges `step` by what `seen` showed: a pot moved when it moved more than `noise_um`
/// and more than a third of the step.
pub fn judge(step: &Step, seen: &Observation, noise_um: i32) -> StepVerdict {
    let moved = |i: usize| seen.moved_um.get(i).copied().unwrap_or(0);
    let threshold = |delta: i32| noise_um.max(delta.abs() / 3);
    let smallest_step = step.moves.iter().map(|(_, d)| d.abs()).min().unwrap_or(0);
    let mut uncommanded: Vec<(usize, i32)> = (0..seen.moved_um.len())
        .filter(|&j| !step.moves(j) && moved(j).abs() > threshold(smallest_step))
        .map(|j| (j, moved(j)))
        .collect();
    let findings = step
        .moves
        .iter()
        .map(|&(i, delta)| {
            let own = moved(i);
            let finding = if own.abs() > threshold(delta) {
                match own.signum() == delta.signum() {
                    true => Finding::Correct { moved_um: own },
                    false => Finding::Reversed { moved_um: own },
                }
            } else if let Some(k) = largest(&uncommanded) {
                let (other, moved_um) = uncommanded.remove(k);
                Finding::MovesAnother { other, moved_um }
            } else {
                Finding::NoMotion {
                    stalled: seen.stalled.contains(&i),
                }
            };
            (i, finding)
        })
        .collect();
    StepVerdict {
        findings,
        uncommanded,
    }
}

/// The index of the largest |move| in `moves`.
fn largest(moves: &[(usize, i32)]) -> Option<usize> {
    (0..moves.len()).max_by_key(|&k| moves[k].1.unsigned_abs())
}

/// The wiring keys of one `[[board.actuators]]` entry, as the session file has them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WiringKeys {
    /// `motor`: the Motor Shield terminal, counted over the stacked shields.
    pub motor: u8,
    /// `adc_channel`: the analog input of its pot.
    pub adc_channel: u8,
    /// `reverse_motor`.
    pub reverse_motor: bool,
}

/// Each finding of `verdict` on `step` in words, with the key of `keys` (indexed by
/// actuator) to change: one line each, the uncommanded moves last.
pub fn explain(step: &Step, verdict: &StepVerdict, keys: &[WiringKeys]) -> Vec<String> {
    let key = |i: usize| keys.get(i).copied();
    let mut lines: Vec<String> = verdict
        .findings
        .iter()
        .map(|(i, finding)| {
            let delta = step.moves.iter().find(|(k, _)| k == i).map_or(0, |m| m.1);
            explain_one(*i, delta, finding, step, key(*i), key)
        })
        .collect();
    lines.extend(verdict.uncommanded.iter().map(|(j, moved_um)| {
        format!(
            "{}: moved {} although only {} was stepped: two actuators on one motor \
             terminal (`motor` of entries {}), or a mechanical coupling",
            actuator_name(*j),
            mm(*moved_um),
            step.name(),
            entries(step, *j)
        )
    }));
    lines
}

fn explain_one(
    i: usize,
    delta_um: i32,
    finding: &Finding,
    step: &Step,
    own: Option<WiringKeys>,
    keys_of: impl Fn(usize) -> Option<WiringKeys>,
) -> String {
    let name = actuator_name(i);
    let entry = i + 1;
    let stepped = format!("{name}: stepped {}", mm(delta_um));
    match *finding {
        Finding::Correct { moved_um } => format!("{stepped}, moved {}: correct", mm(moved_um)),
        Finding::Reversed { moved_um } => {
            let now = own.is_some_and(|k| k.reverse_motor);
            let partner = step
                .moves
                .iter()
                .find(|(k, _)| *k != i)
                .map(|(k, _)| {
                    format!(
                        ", or the motors of {name} and {} are swapped",
                        actuator_name(*k)
                    )
                })
                .unwrap_or_default();
            format!(
                "{stepped}, moved {} the wrong way: its motor's polarity is reversed. Set \
                 `reverse_motor = {}` in [[board.actuators]] entry {entry} (or exchange the \
                 motor's two wires){partner}",
                mm(moved_um),
                !now
            )
        }
        Finding::MovesAnother { other, moved_um } => {
            let (a, b) = (own, keys_of(other));
            let motors = match (a, b) {
                (Some(a), Some(b)) => format!(" ({} and {})", a.motor, b.motor),
                _ => String::new(),
            };
            let channels = match (a, b) {
                (Some(a), Some(b)) => format!(" ({} and {})", a.adc_channel, b.adc_channel),
                _ => String::new(),
            };
            let other_name = actuator_name(other);
            format!(
                "{stepped}: its own pot stayed still, {other_name}'s moved {}. The motors or the \
                 pots of {name} and {other_name} are swapped: if {other_name}'s rod moved, \
                 exchange `motor`{motors}, if {name}'s rod moved, exchange \
                 `adc_channel`{channels}, between [[board.actuators]] entries {entry} and {}",
                mm(moved_um),
                other + 1
            )
        }
        Finding::NoMotion { stalled } => format!(
            "{stepped} and nothing moved{}: its motor is not connected or not powered, \
             `motor = {}` of [[board.actuators]] entry {entry} names a terminal without it, or \
             the rod is jammed",
            match stalled {
                true => " (the board saw a stall)",
                false => "",
            },
            own.map_or_else(|| "?".to_string(), |k| k.motor.to_string())
        ),
    }
}

/// The 1-based entries of `step`'s actuators and of `j`, for a message.
fn entries(step: &Step, j: usize) -> String {
    let mut all: Vec<usize> = step.moves.iter().map(|(i, _)| i + 1).collect();
    all.push(j + 1);
    all.iter()
        .map(usize::to_string)
        .collect::<Vec<_>>()
        .join(", ")
}

fn mm(um: i32) -> String {
    format!("{:+.2} mm", f64::from(um) * 1e-3)
}

#[cfg(test)]
mod tests {
    use super::*;

    const STROKES: [i32; ACTUATORS] = [
        10_000, 10_000, 10_000, 10_000, 10_000, 10_000, 50_000, 50_000, 50_000, 50_000,
    ];

    fn keys() -> Vec<WiringKeys> {
        (0..ACTUATORS as u8)
            .map(|i| WiringKeys {
                motor: i,
                adc_channel: i,
                reverse_motor: false,
            })
            .collect()
    }

    fn seen(moves: &[(usize, i32)]) -> Observation {
        let mut moved_um = vec![3; ACTUATORS];
        for &(i, m) in moves {
            moved_um[i] = m;
        }
        Observation {
            moved_um,
            stalled: vec![],
        }
    }

    #[test]
    fn each_leg_alone_then_each_jaws_cables_in_opposition_toward_the_middle() {
        let mut measured = [5_000; ACTUATORS];
        measured[1] = 9_000;
        measured[6..].copy_from_slice(&[40_000, 10_000, 25_000, 25_000]);
        let all: Vec<usize> = (0..ACTUATORS).collect();
        let steps = plan(&all, &measured, &STROKES, 300);
        assert_eq!(steps.len(), 8);
        assert_eq!(steps[0].moves, vec![(0, 300)]);
        assert_eq!(
            steps[1].moves,
            vec![(1, -300)],
            "near its end: back toward the middle"
        );
        assert_eq!(steps[6].moves, vec![(6, -300), (7, 300)]);
        assert_eq!(steps[7].moves, vec![(8, 300), (9, -300)]);
        assert_eq!(steps[6].name(), "cables 1 and 2");
        assert_eq!(steps[2].name(), "leg 3");
        // A cable selects its jaw's pair; nothing else is planned.
        let some = plan(&[2, 9], &measured, &STROKES, 300);
        assert_eq!(some.len(), 2);
        assert_eq!(some[1].moves, vec![(8, 300), (9, -300)]);
    }

    #[test]
    fn a_ramp_moves_at_its_speed_and_stops_at_the_step() {
        assert_eq!(ramp(1_000, 300, 1_000.0, 0.0), 1_000);
        assert_eq!(ramp(1_000, 300, 1_000.0, 0.1), 1_100);
        assert_eq!(ramp(1_000, -300, 1_000.0, 0.1), 900);
        assert_eq!(ramp(1_000, -300, 1_000.0, 9.0), 700);
        assert_eq!(ramp(1_000, 300, 1_000.0, -1.0), 1_000);
        assert_eq!(
            ramp(1_000, 300, f64::NAN, 1.0),
            1_000,
            "no speed, no motion"
        );
    }

    #[test]
    fn a_correct_actuator_moves_its_own_pot_the_way_it_was_stepped_and_no_other() {
        let step = Step {
            moves: vec![(0, 300)],
        };
        let verdict = judge(&step, &seen(&[(0, 290)]), 20);
        assert!(verdict.is_correct(), "{verdict:?}");
        let lines = explain(&step, &verdict, &keys());
        assert_eq!(
            lines,
            vec!["leg 1: stepped +0.30 mm, moved +0.29 mm: correct"]
        );
    }

    #[test]
    fn a_reversed_motor_is_named_with_the_key_that_reverses_it() {
        let step = Step {
            moves: vec![(3, 300)],
        };
        let verdict = judge(&step, &seen(&[(3, -450)]), 20);
        assert_eq!(
            verdict.findings,
            vec![(3, Finding::Reversed { moved_um: -450 })]
        );
        let line = &explain(&step, &verdict, &keys())[0];
        assert!(
            line.contains("leg 4: stepped +0.30 mm, moved -0.45 mm the wrong way"),
            "{line}"
        );
        assert!(
            line.contains("`reverse_motor = true` in [[board.actuators]] entry 4"),
            "{line}"
        );
        let mut reversed = keys();
        reversed[3].reverse_motor = true;
        let line = &explain(&step, &verdict, &reversed)[0];
        assert!(line.contains("`reverse_motor = false`"), "{line}");
    }

    #[test]
    fn swapped_motors_or_pots_name_both_entries_and_both_keys() {
        let step = Step {
            moves: vec![(1, 300)],
        };
        let verdict = judge(&step, &seen(&[(1, 2), (2, 420)]), 20);
        assert_eq!(
            verdict.findings,
            vec![(
                1,
                Finding::MovesAnother {
                    other: 2,
                    moved_um: 420
                }
            )]
        );
        assert!(verdict.uncommanded.is_empty(), "explained by the swap");
        let line = &explain(&step, &verdict, &keys())[0];
        for needle in [
            "leg 2: stepped +0.30 mm: its own pot stayed still, leg 3's moved +0.42 mm",
            "exchange `motor` (1 and 2)",
            "exchange `adc_channel` (1 and 2)",
            "entries 2 and 3",
        ] {
            assert!(line.contains(needle), "{needle:?} in {line}");
        }
    }

    #[test]
    fn nothing_moving_and_a_stray_move_are_each_said() {
        let step = Step {
            moves: vec![(6, 300), (7, -300)],
        };
        let mut observation = seen(&[(6, 310), (7, 0)]);
        observation.stalled = vec![7];
        let verdict = judge(&step, &observation, 20);
        assert_eq!(
            verdict.findings[1],
            (7, Finding::NoMotion { stalled: true })
        );
        assert!(!verdict.is_correct());
        let line = &explain(&step, &verdict, &keys())[1];
        assert!(
            line.contains("cable 2: stepped -0.30 mm and nothing moved (the board saw a stall)"),
            "{line}"
        );
        assert!(
            line.contains("`motor = 7` of [[board.actuators]] entry 8"),
            "{line}"
        );

        let verdict = judge(&step, &seen(&[(6, 300), (7, -290), (0, 150)]), 20);
        assert_eq!(verdict.uncommanded, vec![(0, 150)]);
        let line = &explain(&step, &verdict, &keys())[2];
        assert!(
            line.starts_with("leg 1: moved +0.15 mm although only cables 1 and 2"),
            "{line}"
        );
        assert!(line.contains("entries 7, 8, 1"), "{line}");
    }

    #[test]
    fn noise_below_the_threshold_is_not_a_move() {
        let step = Step {
            moves: vec![(0, 300)],
        };
        // 90 um is under a third of the step: not a move, so nothing moved.
        let verdict = judge(&step, &seen(&[(0, 90), (5, 60)]), 20);
        assert_eq!(
            verdict.findings,
            vec![(0, Finding::NoMotion { stalled: false })]
        );
        assert!(verdict.uncommanded.is_empty());
    }
}
