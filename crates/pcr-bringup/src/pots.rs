//! The potentiometer calibration: each actuator is driven at a low duty to each end stop
//! of its stroke in turn, the board's stall monitor stops it there, and the pot's counts
//! at the two ends become the two calibration points of its `[[board.actuators]]` entry
//! (`adc_a` at the retracted end, 0 um; `adc_b` at full stroke).
//!
//! Before calibration the board's micrometres mean nothing, so the actuator is
//! configured in **count space** ([`CountSpace`]): a calibration that makes the board's
//! position a fixed multiple of the pot's counts, increasing as the rod extends (the
//! direction the session's present calibration says the pot turns), over the board's
//! whole position range. The host then drives the rod by keeping its target a fixed lead
//! ([`LEAD_COUNTS`]) beyond the measured position: the output saturates at the tool's duty
//! cap, the target never runs far ahead of the rod, and at the end stop the rod stops
//! while the duty stays high, which is the board's stall.

use serde::Serialize;

/// Board micrometres per ADC count in count space.
pub const UM_PER_COUNT: i32 = 250;

/// The count whose count-space position is 0 um: the middle of the 10-bit range, so every
/// count (0..=1023) maps inside the board's +-250 000 um.
pub const MIDDLE_COUNT: i32 = 500;

/// How far the target leads the measured position while driving to an end, counts.
pub const LEAD_COUNTS: i32 = 40;

/// The fewest counts a pot must move between the two end stops: an L12 pot spans about
/// 980 of the 1024; a quarter of the range left means a slipping coupling, a wiper that
/// does not reach, or a rod that did not move.
pub const MIN_TRAVEL_COUNTS: f64 = 256.0;

/// The mapping between ADC counts and the board's positions while calibrating.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct CountSpace {
    /// The pot's counts rise as the rod extends.
    pub rising: bool,
}

impl CountSpace {
    /// The count space of a pot whose present calibration maps `adc_a` to `um_a` and
    /// `adc_b` to `um_b`: it turns the way that calibration says (the wiring check has
    /// confirmed the motor's direction against it).
    pub fn of_calibration(adc_a: u16, um_a: i32, adc_b: u16, um_b: i32) -> Self {
        let counts_up = adc_b > adc_a;
        let um_up = um_b > um_a;
        Self {
            rising: counts_up == um_up,
        }
    }

    fn sign(self) -> i32 {
        match self.rising {
            true => 1,
            false => -1,
        }
    }

    /// The two calibration points `(adc_a, um_a, adc_b, um_b)` that make the board's
    /// position `sign * (counts - MIDDLE_COUNT) * UM_PER_COUNT`.
    pub fn points(self) -> (u16, i32, u16, i32) {
        let s = self.sign();
        (
            0,
            -s * MIDDLE_COUNT * UM_PER_COUNT,
            1000,
            s * (1000 - MIDDLE_COUNT) * UM_PER_COUNT,
        )
    }

    /// The pot's counts at a board position in count space.
    pub fn counts(self, position_um: f64) -> f64 {
        f64::from(self.sign()) * position_um / f64::from(UM_PER_COUNT) + f64::from(MIDDLE_COUNT)
    }

    /// The board position in count space of a pot reading, um.
    pub fn position_um(self, counts: f64) -> i32 {
        let um =
            f64::from(self.sign()) * (counts - f64::from(MIDDLE_COUNT)) * f64::from(UM_PER_COUNT);
        // Counts are 0..=1023 (or their mean): within +-130 000 um.
        um.round() as i32
    }
}

/// An end of the stroke.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum End {
    /// Fully retracted: the stroke's 0 mm.
    Retracted,
    /// Fully extended: the stroke's full length.
    Extended,
}

impl End {
    /// The target while driving toward this end from `measured_um` (count space).
    pub fn target_um(self, measured_um: i32) -> i32 {
        let lead = LEAD_COUNTS * UM_PER_COUNT;
        match self {
            End::Retracted => measured_um.saturating_sub(lead),
            End::Extended => measured_um.saturating_add(lead),
        }
    }

    /// "retracted" / "extended".
    pub fn name(self) -> &'static str {
        match self {
            End::Retracted => "retracted",
            End::Extended => "extended",
        }
    }
}

/// The pot's mean counts at both end stops.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PotEnds {
    /// At the retracted end stop.
    pub retracted_counts: f64,
    /// At the extended end stop.
    pub extended_counts: f64,
}

/// The calibration points of one `[[board.actuators]]` entry.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct PotCalibration {
    /// `adc_a`: the counts at the retracted end.
    pub adc_a: u16,
    /// `um_a`: 0, the retracted end.
    pub um_a: i32,
    /// `adc_b`: the counts at the extended end.
    pub adc_b: u16,
    /// `um_b`: the actuator's stroke.
    pub um_b: i32,
}

/// Why measured ends cannot be a calibration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "problem", rename_all = "snake_case")]
pub enum PotProblem {
    /// The pot moved too little between the end stops.
    TooLittleTravel {
        /// Counts between the two ends.
        travel_counts: f64,
    },
    /// The pot turned the other way than its calibration said (its counts fell as the rod
    /// was driven out): a reversed motor or a pot wired end for end.
    Backwards,
    /// An end reads within the open-wire margin of a rail: the board would fault there.
    InsideMargin {
        /// Which end.
        end: End,
        /// Its counts.
        counts: f64,
        /// `pot_margin_counts` of the session.
        margin: u8,
    },
}

impl PotEnds {
    /// The calibration these ends give an actuator of `stroke_um`, or why they cannot:
    /// an end within `margin` counts of either rail (`pot_margin_counts`), travel under
    /// [`MIN_TRAVEL_COUNTS`], or a pot that fell as the rod extended.
    pub fn calibration(
        &self,
        space: CountSpace,
        stroke_um: i32,
        margin: u8,
    ) -> Result<PotCalibration, PotProblem> {
        let along = match space.rising {
            true => self.extended_counts - self.retracted_counts,
            false => self.retracted_counts - self.extended_counts,
        };
        if along < 0.0 {
            return Err(PotProblem::Backwards);
        }
        if along < MIN_TRAVEL_COUNTS {
            return Err(PotProblem::TooLittleTravel {
                travel_counts: along,
            });
        }
        for (end, counts) in [
            (End::Retracted, self.retracted_counts),
            (End::Extended, self.extended_counts),
        ] {
            let m = f64::from(margin);
            if counts < m || counts > 1023.0 - m {
                return Err(PotProblem::InsideMargin {
                    end,
                    counts,
                    margin,
                });
            }
        }
        Ok(PotCalibration {
            adc_a: rounded_count(self.retracted_counts),
            um_a: 0,
            adc_b: rounded_count(self.extended_counts),
            um_b: stroke_um,
        })
    }
}

/// A mean count as the config's integer count: inside 0..=1023 by [`PotEnds::calibration`].
fn rounded_count(counts: f64) -> u16 {
    counts.round().clamp(0.0, 1023.0) as u16
}

/// `problem` in words for actuator `name`, with what to check or change.
pub fn explain(name: &str, problem: &PotProblem) -> String {
    match problem {
        PotProblem::TooLittleTravel { travel_counts } => format!(
            "{name}: its pot moved only {travel_counts:.0} counts between the end stops (an L12 pot spans about 980): a slipping pot coupling, a wiper that does not reach, or a rod that did not move; not calibrated"
        ),
        PotProblem::Backwards => format!(
            "{name}: its pot's counts fell as the rod was driven out, against its present calibration (`adc_a`/`um_a`, `adc_b`/`um_b`): either the motor runs reversed (`reverse_motor`, or its two wires) or the pot reads end for end (its reference wires); watch the rod with `pcr board check-wiring`; not calibrated"
        ),
        PotProblem::InsideMargin { end, counts, margin } => format!(
            "{name}: at the {} end its pot reads {counts:.1} counts, within `pot_margin_counts = {margin}` of a rail, where the board takes it for an open wire: adjust the pot's span or mounting; not calibrated",
            end.name()
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn count_space_round_trips_and_spans_every_count_inside_the_boards_range() {
        for rising in [true, false] {
            let space = CountSpace { rising };
            let (adc_a, um_a, adc_b, um_b) = space.points();
            for counts in [0.0, 20.25, 500.0, 1003.5, 1023.0] {
                let um = space.position_um(counts);
                assert!(um.abs() <= 250_000);
                assert!((space.counts(f64::from(um)) - counts).abs() < 0.01);
                // The board's own linear map through the two points gives the same um.
                let board = f64::from(um_a)
                    + (counts - f64::from(adc_a)) * f64::from(um_b - um_a)
                        / f64::from(adc_b - adc_a);
                assert!((board - f64::from(um)).abs() <= 0.5);
            }
            assert_eq!(space.position_um(600.0) > space.position_um(400.0), rising);
        }
    }

    #[test]
    fn the_direction_follows_the_present_calibration() {
        assert!(CountSpace::of_calibration(100, 814, 900, 8952).rising);
        assert!(!CountSpace::of_calibration(900, 814, 100, 8952).rising);
        assert!(!CountSpace::of_calibration(100, 8952, 900, 814).rising);
    }

    #[test]
    fn the_target_leads_the_rod_toward_the_end() {
        assert_eq!(End::Extended.target_um(1000), 11_000);
        assert_eq!(End::Retracted.target_um(1000), -9_000);
    }

    #[test]
    fn ends_give_the_two_points_or_say_why_not() {
        let rising = CountSpace { rising: true };
        let ends = PotEnds {
            retracted_counts: 30.4,
            extended_counts: 990.6,
        };
        assert_eq!(
            ends.calibration(rising, 10_000, 10),
            Ok(PotCalibration {
                adc_a: 30,
                um_a: 0,
                adc_b: 991,
                um_b: 10_000
            })
        );
        let falling = PotEnds {
            retracted_counts: 990.6,
            extended_counts: 30.4,
        };
        assert_eq!(
            falling
                .calibration(CountSpace { rising: false }, 10_000, 10)
                .map(|c| (c.adc_a, c.adc_b)),
            Ok((991, 30))
        );
        assert_eq!(
            falling.calibration(rising, 10_000, 10),
            Err(PotProblem::Backwards)
        );
        let short = PotEnds {
            retracted_counts: 400.0,
            extended_counts: 600.0,
        };
        assert!(matches!(
            short.calibration(rising, 10_000, 10),
            Err(PotProblem::TooLittleTravel { .. })
        ));
        let railed = PotEnds {
            retracted_counts: 5.0,
            extended_counts: 990.0,
        };
        let Err(problem) = railed.calibration(rising, 10_000, 10) else {
            panic!("a pot inside the margin is a calibration");
        };
        assert_eq!(
            problem,
            PotProblem::InsideMargin {
                end: End::Retracted,
                counts: 5.0,
                margin: 10
            }
        );
        assert!(explain("leg 2", &problem).contains("`pot_margin_counts = 10`"));
    }
}
