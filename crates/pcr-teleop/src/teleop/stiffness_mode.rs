//! The core's side of the passive stiffness mode (`[teleop.stiffness]`, seed Sec. 5.2):
//! switching it, asking the IK thread for its gain, and each engaged tick's leg
//! setpoints from the sensed leg forces, gated like every step.
//!
//! * **Switching.** A press of the operator's switch (`toggle_stiffness`) turns the mode
//!   on (or off); `start_on` turns it on at start-up. On is first `Requested`: once the
//!   commanded state is seeded and no fault is latched, the tick asks the IK thread for
//!   the gain at the accepted pose (`g_d`) instead of a step, and the mode is `On` when
//!   the gain comes back, off with the refusal's reason when it was refused. A gain that
//!   misses its tick's deadline is asked for again on the next.
//! * **The loop.** While on and engaged, each tick's legs are
//!   [`StiffnessLoop::next_legs`] of the last commanded legs and the sensed `tau`; they
//!   are solved forward under the sensed load and gated (strain, stability, strokes,
//!   speed, lead, cables) on the IK thread, and re-gated here. The operator's motion is
//!   not followed in the mode (the jaws are). A refused or late answer holds the legs (a
//!   late one counts towards the IK fault as a late step does).
//! * **Off.** Releasing the deadman holds the legs where they are (the loop waits);
//!   any fault (a stale or missing force estimate while engaged is one) switches the
//!   mode off, and switching it on again takes the operator.

use super::{Event, StiffnessMode, StiffnessOff, Teleop};
use crate::board::LinkStatus;
use crate::gate::check_solution;
use crate::ik::{IkStatus, LEGS};
use crate::input::OperatorCommand;
use crate::search::{LegsJob, LegsResult, StiffnessAnswer, StiffnessJob};
use crate::stiffness::{StiffnessGain, StiffnessRefusal};

impl Teleop {
    /// A press of the stiffness switch: on from off (refused without
    /// `[teleop.stiffness]`, or with a fault latched or the link down), off otherwise.
    pub(super) fn switch_stiffness(&mut self, command: &OperatorCommand, events: &mut Vec<Event>) {
        let pressed = command.toggle_stiffness && !self.stiffness_was_held;
        self.stiffness_was_held = command.toggle_stiffness;
        if !pressed {
            return;
        }
        if self.stiffness_loop.is_none() {
            events.push(Event::StiffnessRefused(StiffnessRefusal::NotConfigured));
            return;
        }
        match self.stiffness {
            StiffnessMode::Off if self.fault.is_none() && self.link == LinkStatus::Up => {
                self.stiffness = StiffnessMode::Requested;
            }
            StiffnessMode::Off => {}
            StiffnessMode::Requested | StiffnessMode::On(_) => {
                self.stiffness_off(StiffnessOff::Operator, events);
            }
        }
    }

    /// Switches the mode off (said once): the legs hold where they are.
    pub(super) fn stiffness_off(&mut self, why: StiffnessOff, events: &mut Vec<Event>) {
        if self.stiffness != StiffnessMode::Off {
            self.stiffness = StiffnessMode::Off;
            events.push(Event::StiffnessOff(why));
        }
    }

    /// The design of the gain at the accepted pose, when the mode was switched on and
    /// the commanded state is seeded with no fault.
    pub(super) fn stiffness_job(&mut self) -> Option<StiffnessJob> {
        let wanted = self.stiffness == StiffnessMode::Requested
            && self.seeded
            && self.fault.is_none()
            && self.link == LinkStatus::Up;
        if !wanted {
            return None;
        }
        self.next_job += 1;
        Some(StiffnessJob {
            id: self.next_job,
            pose: self.accepted,
        })
    }

    /// The mode is on with the designed gain, or off with the refusal (an answer to a
    /// request switched off meanwhile changes nothing).
    pub(super) fn apply_stiffness_gain(
        &mut self,
        answer: &StiffnessAnswer,
        events: &mut Vec<Event>,
    ) {
        if self.stiffness != StiffnessMode::Requested {
            return;
        }
        match answer.gain {
            Ok(gain) => {
                self.stiffness = StiffnessMode::On(gain);
                events.push(Event::StiffnessOn {
                    alpha: gain.alpha,
                    loop_radius: gain.loop_radius,
                });
            }
            Err(why) => {
                self.stiffness = StiffnessMode::Off;
                events.push(Event::StiffnessRefused(why));
            }
        }
    }

    /// This tick's leg setpoints of the loop with the sensed leg forces, to gate; none
    /// when they would not move (or with no fresh estimate, which latched a fault).
    pub(super) fn stiffness_step(&mut self, gain: &StiffnessGain) -> Option<LegsJob> {
        let stiffness_loop = self.stiffness_loop?;
        let sensed = self.sensed?;
        let step = stiffness_loop.next_legs(gain, &self.legs_m, &sensed.tau_n);
        if step.legs_m == self.legs_m {
            return None;
        }
        self.stiffness_clamped = step.clamped;
        self.next_job += 1;
        Some(LegsJob {
            id: self.next_job,
            legs_m: step.legs_m,
            from: self.accepted,
            reference: self.reference(),
            jaw_rad: self.jaw_rad,
            limits: self.limits,
            cable_map: self.cable_map,
            tip_wrench: self.tip_wrench(),
        })
    }

    /// Commands the loop's legs when they passed the IK thread's gate and pass it here
    /// again; holds otherwise (a follow that did not converge where the last accepted
    /// pose does not solve either counts as an IK failure, as a step's does).
    pub(super) fn apply_legs(
        &mut self,
        job: &LegsJob,
        result: &LegsResult,
        events: &mut Vec<Event>,
    ) {
        let outcome = &result.followed.outcome;
        let regated = result.verdict.and_then(|()| {
            let cables = self.cable_map.cables(&job.legs_m, &self.jaw_rad);
            check_solution(&self.limits, outcome, &cables, &self.reference())
        });
        match regated {
            Ok(()) => {
                self.legs_m = job.legs_m;
                self.accepted = result.followed.pose;
                self.accepted_compliance_m_per_n = outcome.compliance_m_per_n;
                self.accepted_max_strain = outcome.worst_strain();
                self.gated_legs_m = Some(job.legs_m);
                self.ik_failures = 0;
                let largest_offset_m = self.stiffness_offsets_m().map_or(0.0, |o| largest(&o));
                events.push(Event::StiffnessStep {
                    largest_offset_m,
                    clamped: self.stiffness_clamped,
                });
            }
            Err(rejection) => {
                events.push(Event::StepRejected(rejection));
                match (result.followed.status, result.held_pose_solves) {
                    (IkStatus::Converged, _) | (_, Some(true)) => self.ik_failures = 0,
                    _ => self.count_ik_failure(events),
                }
            }
        }
    }
}

/// The largest magnitude of `values`.
fn largest(values: &[f64; LEGS]) -> f64 {
    values.iter().fold(0.0, |a, v| a.max(v.abs()))
}
