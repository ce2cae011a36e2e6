//! The channels of a recording: topic, schema name and JSON Schema of each, and the
//! [`Message`] trait tying a message type to its channel.

use schemars::{JsonSchema, Schema};
use serde::Serialize;

use crate::messages::{
    CommandMsg, ExperimentMsg, FaultMsg, ForceMsg, GateMsg, IkMsg, InputMsg, InputStatsMsg,
    LinkStatsMsg, SetpointsMsg, StateMsg, TargetMsg, TelemetryMsg, TrackerMsg,
};
use crate::wellknown::{FrameTransforms, SceneUpdate};

/// Message encoding of every channel.
pub const MESSAGE_ENCODING: &str = "json";
/// Schema encoding of every schema.
pub const SCHEMA_ENCODING: &str = "jsonschema";

/// Every channel a recording has (all are registered when the file is created, so each
/// has its schema even when it carries no message).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Channel {
    /// `/pcr/state`: [`StateMsg`], every tick.
    State,
    /// `/pcr/target`: [`TargetMsg`], every tick.
    Target,
    /// `/pcr/ik`: [`IkMsg`], every tick with a search.
    Ik,
    /// `/pcr/gate`: [`GateMsg`], every gate decision.
    Gate,
    /// `/pcr/setpoints`: [`SetpointsMsg`], every setpoint sent.
    Setpoints,
    /// `/pcr/telemetry`: [`TelemetryMsg`], every sample consumed.
    Telemetry,
    /// `/pcr/faults`: [`FaultMsg`], every fault latched, cleared or refused.
    Faults,
    /// `/pcr/command`: [`CommandMsg`], the arbitrated operator command every tick.
    Command,
    /// `/pcr/input`: [`InputMsg`], every raw input event.
    Input,
    /// `/tf`: `foxglove.FrameTransforms` (base to end effector).
    Transforms,
    /// `/scene`: `foxglove.SceneUpdate` (rods coloured by strain, jaws).
    Scene,
    /// `/pcr/link`: [`LinkStatsMsg`], the link's counters once a second.
    LinkStats,
    /// `/pcr/input_stats`: [`InputStatsMsg`], the input's counters once a second.
    InputStats,
    /// `/pcr/tracker`: [`TrackerMsg`], the optical tracker's streams every tick of a
    /// session with a tracker.
    Tracker,
    /// `/pcr/experiment`: [`ExperimentMsg`], each moment of an experiment's playlist.
    Experiment,
    /// `/pcr/force`: [`ForceMsg`], the tip wrench sensed from the load cells every tick
    /// of a session with `[teleop.sensing]`.
    Force,
}

impl Channel {
    /// Every channel, in channel-id order.
    pub const ALL: [Channel; 16] = [
        Channel::State,
        Channel::Target,
        Channel::Ik,
        Channel::Gate,
        Channel::Setpoints,
        Channel::Telemetry,
        Channel::Faults,
        Channel::Command,
        Channel::Input,
        Channel::Transforms,
        Channel::Scene,
        Channel::LinkStats,
        Channel::InputStats,
        Channel::Tracker,
        Channel::Experiment,
        Channel::Force,
    ];

    /// The topic.
    pub fn topic(self) -> &'static str {
        match self {
            Channel::State => "/pcr/state",
            Channel::Target => "/pcr/target",
            Channel::Ik => "/pcr/ik",
            Channel::Gate => "/pcr/gate",
            Channel::Setpoints => "/pcr/setpoints",
            Channel::Telemetry => "/pcr/telemetry",
            Channel::Faults => "/pcr/faults",
            Channel::Command => "/pcr/command",
            Channel::Input => "/pcr/input",
            Channel::Transforms => "/tf",
            Channel::Scene => "/scene",
            Channel::LinkStats => "/pcr/link",
            Channel::InputStats => "/pcr/input_stats",
            Channel::Tracker => "/pcr/tracker",
            Channel::Experiment => "/pcr/experiment",
            Channel::Force => "/pcr/force",
        }
    }

    /// The schema name (Foxglove's for the well-known types, `pcr.*` for ours).
    pub fn schema_name(self) -> &'static str {
        match self {
            Channel::State => "pcr.State",
            Channel::Target => "pcr.Target",
            Channel::Ik => "pcr.Ik",
            Channel::Gate => "pcr.Gate",
            Channel::Setpoints => "pcr.Setpoints",
            Channel::Telemetry => "pcr.Telemetry",
            Channel::Faults => "pcr.Fault",
            Channel::Command => "pcr.Command",
            Channel::Input => "pcr.Input",
            Channel::Transforms => "foxglove.FrameTransforms",
            Channel::Scene => "foxglove.SceneUpdate",
            Channel::LinkStats => "pcr.LinkStats",
            Channel::InputStats => "pcr.InputStats",
            Channel::Tracker => "pcr.Tracker",
            Channel::Experiment => "pcr.Experiment",
            Channel::Force => "pcr.Force",
        }
    }

    /// The JSON Schema of the channel's messages: derived from the Rust type, then
    /// rewritten into the subset the Foxglove app parses (see `src/schema.rs`).
    pub fn schema(self) -> Schema {
        let derived = self.derived_schema();
        // Every channel's rewrite is checked by the tests; the derived schema is the
        // (valid, only less app-friendly) fallback.
        crate::schema::foxglove_compatible(derived.as_value())
            .ok()
            .and_then(|value| Schema::try_from(value).ok())
            .unwrap_or(derived)
    }

    pub(crate) fn derived_schema(self) -> Schema {
        match self {
            Channel::State => schemars::schema_for!(StateMsg),
            Channel::Target => schemars::schema_for!(TargetMsg),
            Channel::Ik => schemars::schema_for!(IkMsg),
            Channel::Gate => schemars::schema_for!(GateMsg),
            Channel::Setpoints => schemars::schema_for!(SetpointsMsg),
            Channel::Telemetry => schemars::schema_for!(TelemetryMsg),
            Channel::Faults => schemars::schema_for!(FaultMsg),
            Channel::Command => schemars::schema_for!(CommandMsg),
            Channel::Input => schemars::schema_for!(InputMsg),
            Channel::Transforms => schemars::schema_for!(FrameTransforms),
            Channel::Scene => schemars::schema_for!(SceneUpdate),
            Channel::LinkStats => schemars::schema_for!(LinkStatsMsg),
            Channel::InputStats => schemars::schema_for!(InputStatsMsg),
            Channel::Tracker => schemars::schema_for!(TrackerMsg),
            Channel::Experiment => schemars::schema_for!(ExperimentMsg),
            Channel::Force => schemars::schema_for!(ForceMsg),
        }
    }

    /// The schema as the bytes stored in the file.
    pub fn schema_json(self) -> Vec<u8> {
        // A derived schema is a JSON value; serialising a value cannot fail.
        serde_json::to_vec(&self.schema()).unwrap_or_default()
    }

    /// The channel with this topic, if it is one of ours.
    pub fn from_topic(topic: &str) -> Option<Channel> {
        Channel::ALL.into_iter().find(|c| c.topic() == topic)
    }

    /// Position in [`Channel::ALL`].
    pub(crate) fn index(self) -> usize {
        self as usize
    }
}

/// A message type that is recorded on one channel. (Owned and `Send`: the recorder
/// hands a copy to its writer thread, which serialises it off the tick.)
pub trait Message: Serialize + JsonSchema + Clone + Send + 'static {
    /// Its channel.
    const CHANNEL: Channel;

    /// Monotonic time of the message, ns since the start of the session.
    fn t_ns(&self) -> u64;
}

macro_rules! stamped_message {
    ($($ty:ty => $channel:expr),* $(,)?) => {
        $(impl Message for $ty {
            const CHANNEL: Channel = $channel;
            fn t_ns(&self) -> u64 {
                self.stamp.t_ns
            }
        })*
    };
}

stamped_message! {
    StateMsg => Channel::State,
    TargetMsg => Channel::Target,
    IkMsg => Channel::Ik,
    GateMsg => Channel::Gate,
    SetpointsMsg => Channel::Setpoints,
    TelemetryMsg => Channel::Telemetry,
    FaultMsg => Channel::Faults,
    CommandMsg => Channel::Command,
    InputMsg => Channel::Input,
    LinkStatsMsg => Channel::LinkStats,
    InputStatsMsg => Channel::InputStats,
    TrackerMsg => Channel::Tracker,
    ExperimentMsg => Channel::Experiment,
    ForceMsg => Channel::Force,
}

impl Message for FrameTransforms {
    const CHANNEL: Channel = Channel::Transforms;
    fn t_ns(&self) -> u64 {
        self.transforms.first().map_or(0, |t| t.timestamp.ns())
    }
}

impl Message for SceneUpdate {
    const CHANNEL: Channel = Channel::Scene;
    fn t_ns(&self) -> u64 {
        self.entities.first().map_or(0, |e| e.timestamp.ns())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_channel_has_a_distinct_topic_and_an_object_schema() {
        for (i, channel) in Channel::ALL.into_iter().enumerate() {
            assert_eq!(channel.index(), i);
            assert_eq!(Channel::from_topic(channel.topic()), Some(channel));
            let schema = channel.schema();
            assert_eq!(
                schema.get("type"),
                Some(&serde_json::json!("object")),
                "{channel:?}"
            );
        }
        assert_eq!(Channel::from_topic("/nope"), None);
    }
}
