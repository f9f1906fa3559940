
pub mod config;
pub mod eval;
pub mod feedback;
pub mod lockstep;
pub mod mapping;
pub mod plot;
pub mod tlx;
pub mod xi;
pub mod cases;
pub mod core;
pub mod stack;
pub mod task;
pub mod record;
pub mod study;
