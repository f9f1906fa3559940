/// Every service name of one stack, derived from its prefix in one place.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ServiceNames {
    pub prefix: String,
}

impl ServiceNames {
    pub fn new(prefix: &str) -> Self {
        Self { prefix: prefix.to_owned() }
    }
    fn name(&self, leaf: &str) -> String {
        format!("{}/{}", self.prefix, leaf)
    }
    /// [`crate::StylusState`], latest value
    pub fn stylus(&self) -> String {
        self.name("stylus")
    }
    /// event that wakes teleopd on each stylus sample
    pub fn stylus_event(&self) -> String {
        self.name("stylus/event")
    }
    /// [`crate::ForceCommand`], latest value
    pub fn force(&self) -> String {
        self.name("force")
    }
    /// event that wakes the haptic loop when teleopd's force answering a stylus sample is out
    pub fn force_event(&self) -> String {
        self.name("force/event")
    }
    /// [`crate::RobotCommand`], latest value
    pub fn robot_command(&self) -> String {
        self.name("robot_command")
    }
    /// event: a new [`crate::RobotCommand`] is out (whoever publishes it notifies: teleopd, or
    /// the robot station's bridge), so that a reader need not poll
    pub fn robot_command_event(&self) -> String {
        self.name("robot_command/event")
    }
    /// [`crate::RobotFeedback`], latest value
    pub fn robot_feedback(&self) -> String {
        self.name("robot_feedback")
    }
    /// event: this tick's [`crate::RobotFeedback`] (and the truth and scan published with it) is
    /// out (robot-proxy, or the operator station's bridge)
    pub fn robot_feedback_event(&self) -> String {
        self.name("robot_feedback/event")
    }
    /// [`crate::LinkStatus`], twice a second (teleop-link's bridge, when the stations are apart)
    pub fn link_status(&self) -> String {
        self.name("link/status")
    }
    /// [`crate::HapticStats`], once a second
    pub fn haptic_stats(&self) -> String {
        self.name("haptic_stats")
    }
    /// [`crate::SimTruth`], latest value (simulator backend only)
    pub fn sim_truth(&self) -> String {
        self.name("sim/truth")
    }
    /// [`crate::LaserScan`], latest value, once per scan (either backend)
    pub fn laser(&self) -> String {
        self.name("laser")
    }
    /// [`crate::SimWorld`], once a second (simulator backend only)
    pub fn sim_world(&self) -> String {
        self.name("sim/world")
    }
    /// [`crate::SimRoom`], latest value, once a second (simulator backend only)
    pub fn sim_room(&self) -> String {
        self.name("sim/room")
    }
    /// The iceoryx2 file prefix for this stack, so its shared-memory files and node
    /// directories never mix with another stack's.
    pub fn file_prefix(&self) -> String {
        format!("tlp_{}_", self.prefix)
    }
}

/// How many samples a subscriber keeps: only the newest matters on every channel (a stale force
/// or command is worse than none), so buffers hold one and safe overflow replaces it.
pub const LATEST_VALUE_BUFFER: usize = 1;
/// Subscribers per service: the consuming process plus tools that listen in (demo status line,
/// recorders, benchmarks).
pub const MAX_SUBSCRIBERS: usize = 8;
pub const MAX_PUBLISHERS: usize = 2;
pub const MAX_NODES: usize = 16;
