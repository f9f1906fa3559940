//! The link between the operator's station and the robot's, as pure logic (no I/O): what the
//! `teleop-link` bridges put on the wire ([`wire`]), which channels go which way
//! ([`channels`]), how they estimate the other station's clock ([`clock`]), what they accept from
//! the link and how they restamp it ([`accept`]), the link model the relay and the lockstep loop
//! share ([`model`]), how fast a bridge may send ([`pace`]), and `[link]` ([`config`]).

pub mod accept;
pub mod channels;
pub mod clock;
pub mod config;
pub mod model;
pub mod pace;
pub mod wire;
