//! The end-effector pose for 3D Slicer (`[pose_publisher]`): a tick observer that hands
//! each tick's accepted end-effector target (the pose on `/pcr/target`, the robot base
//! frame) to pcr-igtl's OpenIGTLink publisher, which queues it for every connected
//! client without waiting (a slow client is dropped, never waited for).

use std::io;
use std::time::SystemTime;

use pcr_config::igtl::PosePublisherConfig;
use pcr_igtl::{PosePublisher, PublisherSettings, PublisherStats, Timestamp};

use crate::daemon::{TickObserver, TickReport};

/// Publishes the accepted end-effector pose every tick.
#[derive(Debug)]
pub struct SlicerPublisher {
    publisher: PosePublisher,
    /// Whether a pose that could not be encoded was logged already (once is enough).
    encode_failure_logged: bool,
}

impl SlicerPublisher {
    /// Listens on `config.bind` (on the current tokio runtime).
    pub fn bind(config: &PosePublisherConfig) -> io::Result<Self> {
        let publisher =
            PosePublisher::bind(PublisherSettings::new(config.bind, config.device.clone()))?;
        Ok(Self {
            publisher,
            encode_failure_logged: false,
        })
    }

    /// What it did so far, for the closing log line.
    pub fn stats(&self) -> PublisherStats {
        self.publisher.stats()
    }
}

impl TickObserver for SlicerPublisher {
    fn observe(&mut self, report: &TickReport) {
        // OpenIGTLink timestamps are wall-clock seconds since the epoch; a clock set
        // before 1970 sends 0, which receivers read as "no timestamp".
        let time = Timestamp::from_system_time(SystemTime::now()).unwrap_or_default();
        if let Err(error) = self.publisher.publish(&report.output.target, time) {
            if !self.encode_failure_logged {
                tracing::warn!(%error, "the end-effector pose cannot be published");
                self.encode_failure_logged = true;
            }
        }
    }
}
