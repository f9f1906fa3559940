//! `run --operator`: the mock stylus in the hand of the simulated operator, who watches the
//! simulator's ground truth (`sim/truth`, published by robot-proxy's simulator backend).

use haptic_driver::operator::Operator;
use haptic_driver::script::StylusSource;
use shm_types::ipc::Inbox;
use shm_types::SimTruth;

/// The operator plus what it watches. Runs in the 1 kHz loop: the only allocation is iceoryx2's
/// own on receive (served by the RT pool); nothing blocks, nothing logs.
pub struct OperatorSource {
    pub op: Operator,
    pub truth: Inbox<SimTruth>,
    /// the loop's start (ns, `shm_types::now_ns` clock): `t_s` counts seconds from here
    pub t_start_ns: u64,
}

impl OperatorSource {
    pub fn new(op: Operator, truth: Inbox<SimTruth>) -> Self {
        Self { op, truth, t_start_ns: 0 }
    }
}

impl StylusSource for OperatorSource {
    fn sample(&mut self, t_s: f64) -> ([f64; 6], u32) {
        // the loop's tick time, on the clock the truth is stamped with
        let now_ns = self.t_start_ns + (t_s * 1e9) as u64;
        if let Some(t) = self.truth.poll(now_ns) {
            self.op.perceive(t_s, &t);
        }
        self.op.sample(t_s)
    }

    fn feel(&mut self, f: [f64; 3]) {
        self.op.feel(f)
    }
}
