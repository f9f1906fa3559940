pub mod eval;
pub mod kinematics;
pub mod mecanum;
pub mod sim;

pub mod config;
pub mod contact;
pub mod driver;
pub mod guard;
pub mod memory;
pub mod proxy;
pub mod ros1;
pub mod scan;
