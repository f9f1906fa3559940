//! The channels the link carries, which way each goes, and the Zenoh key it travels on.

use shm_types::ServiceNames;

/// Which station a bridge serves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Side {
    /// haptic-driver, teleopd and the view: sends commands, receives what the robot reports
    Operator,
    /// robot-proxy: receives commands, sends feedback, scans and (simulator) ground truth
    Robot,
}

impl Side {
    pub fn other(self) -> Side {
        match self {
            Side::Operator => Side::Robot,
            Side::Robot => Side::Operator,
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            Side::Operator => "operator",
            Side::Robot => "robot",
        }
    }
}

/// One iceoryx2 channel mapped onto the link (and the clock exchange of the bridges).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u16)]
pub enum Channel {
    RobotCommand = 1,
    RobotFeedback = 2,
    Laser = 3,
    SimTruth = 4,
    SimWorld = 5,
    SimRoom = 6,
    /// a bridge's clock probe (NTP-style), answered by a [`Channel::Pong`]
    Ping = 16,
    Pong = 17,
}

impl Channel {
    pub const SAMPLES: [Channel; 6] = [Channel::RobotCommand, Channel::RobotFeedback, Channel::Laser, Channel::SimTruth, Channel::SimWorld, Channel::SimRoom];

    pub fn from_u16(c: u16) -> Option<Channel> {
        Self::SAMPLES.into_iter().chain([Channel::Ping, Channel::Pong]).find(|x| *x as u16 == c)
    }

    /// The station that publishes this channel onto the link.
    pub fn source(self) -> Side {
        match self {
            Channel::RobotCommand => Side::Operator,
            _ => Side::Robot,
        }
    }

    /// The sample channels `side` sends.
    pub fn sent_by(side: Side) -> impl Iterator<Item = Channel> {
        Self::SAMPLES.into_iter().filter(move |c| c.source() == side)
    }

    pub fn name(self) -> &'static str {
        match self {
            Channel::RobotCommand => "robot_command",
            Channel::RobotFeedback => "robot_feedback",
            Channel::Laser => "laser",
            Channel::SimTruth => "sim/truth",
            Channel::SimWorld => "sim/world",
            Channel::SimRoom => "sim/room",
            Channel::Ping => "link/ping",
            Channel::Pong => "link/pong",
        }
    }

    /// The iceoryx2 service of this channel in a stack.
    pub fn service(self, names: &ServiceNames) -> String {
        match self {
            Channel::RobotCommand => names.robot_command(),
            Channel::RobotFeedback => names.robot_feedback(),
            Channel::Laser => names.laser(),
            Channel::SimTruth => names.sim_truth(),
            Channel::SimWorld => names.sim_world(),
            Channel::SimRoom => names.sim_room(),
            Channel::Ping | Channel::Pong => String::new(),
        }
    }

    /// The iceoryx2 event whose publisher notifies when a new sample is out, if the channel has
    /// one: the bridge that sends it waits on it, and the bridge that receives it notifies it.
    pub fn event(self, names: &ServiceNames) -> Option<String> {
        match self {
            Channel::RobotCommand => Some(names.robot_command_event()),
            Channel::RobotFeedback => Some(names.robot_feedback_event()),
            _ => None,
        }
    }

    /// The Zenoh key expression: `<key_prefix>/<channel>`; a clock probe also names the station
    /// that sent the ping, so each bridge answers only the other's.
    pub fn key(self, key_prefix: &str, pinger: Side) -> String {
        match self {
            Channel::Ping | Channel::Pong => format!("{key_prefix}/{}/{}", self.name(), pinger.name()),
            _ => format!("{key_prefix}/{}", self.name()),
        }
    }

    /// Whether a lost sample is simply superseded by the next (sent as unreliable datagrams), or
    /// must arrive (the world file, sent once a second, rides the reliable stream).
    pub fn best_effort(self) -> bool {
        !matches!(self, Channel::SimWorld | Channel::SimRoom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_round_trip_and_only_commands_go_to_the_robot() {
        for c in Channel::SAMPLES.into_iter().chain([Channel::Ping, Channel::Pong]) {
            assert_eq!(Channel::from_u16(c as u16), Some(c));
        }
        assert_eq!(Channel::from_u16(0), None);
        assert_eq!(Channel::sent_by(Side::Operator).collect::<Vec<_>>(), vec![Channel::RobotCommand]);
        assert_eq!(Channel::sent_by(Side::Robot).count(), 5);
        assert_eq!(Channel::RobotCommand.key("teleop", Side::Robot), "teleop/robot_command");
        assert_eq!(Channel::Ping.key("lab", Side::Operator), "lab/link/ping/operator");
        assert_eq!(Channel::Laser.service(&ServiceNames::new("t")), "t/laser");
        assert_eq!(Channel::RobotFeedback.event(&ServiceNames::new("t")).as_deref(), Some("t/robot_feedback/event"));
        assert_eq!(Channel::SimTruth.event(&ServiceNames::new("t")), None);
    }
}
