//! What the diagnostic examples share: one lockstep run's case, stack, operator and world from
//! the command line (`CASE [WORLD.toml]`) and the environment (`OP`, `REP`: the population's
//! operator and run, seed 1, as `task-report` draws them).
use robot_proxy::sim::world::World;
use teleop_core::cases::Case;
use teleop_lab::stack::StackConfig;

pub const SEED: u64 = 1;

pub fn env(k: &str, d: &str) -> String {
    std::env::var(k).unwrap_or(d.into())
}

/// The case, the stack with the case and the operator drawn, the world, and (operator, run).
pub fn setup() -> (Case, StackConfig, World, (u64, u64)) {
    let a: Vec<String> = std::env::args().collect();
    let case: Case = a[1].parse().unwrap();
    let world = a.get(2).map(|p| std::fs::read_to_string(p).unwrap()).unwrap_or(robot_proxy::sim::driver::DEFAULT_WORLD.into());
    let mut s = StackConfig::default();
    s.mapping.case = case.config();
    let (i, k): (u64, u64) = (env("OP", "0").parse().unwrap(), env("REP", "0").parse().unwrap());
    s.operator = teleop_lab::evaluation::operator(&s.operator(), SEED, i, k);
    (case, s, World::from_toml_str(&world).unwrap(), (i, k))
}
