//! `run --operator`: the mock stylus in the hand of the simulated operator, who watches the
//! simulator's ground truth (`sim/truth`) and the room (`sim/room`), both published by
//! robot-proxy's simulator backend, and with the stations apart the link's status (its round
//! trip, as the view shows it).

use crossbeam_channel::Receiver;
use haptic_driver::engage::Indicator;
use haptic_driver::script::StylusSource;
use haptic_operator::{Operator, Plan, PlanRequest, Planner};
use serde_json::json;
use shm_types::ipc::{Inbox, Ipc};
use shm_types::offthread::{self, Companion, Lane};
use shm_types::{IpcConfig, LinkStatus, SimRoom, SimTruth};
use std::thread::JoinHandle;
use std::time::Duration;

/// The operator plus what it watches. Runs in the 1 kHz loop: the only allocation is iceoryx2's
/// own on receive (served by the RT pool); nothing blocks, nothing logs. Planning (which
/// allocates) happens on the planner's thread: requests and plans cross bounded lanes.
pub struct OperatorSource {
    pub op: Operator,
    pub truth: Inbox<SimTruth>,
    link: Inbox<LinkStatus>,
    requests: Lane<PlanRequest>,
    plans: Receiver<Plan>,
    planner: Option<JoinHandle<PlannerSummary>>,
    /// the engagement the loop shows the operator
    indicator: Indicator,
}

impl OperatorSource {
    /// The operator and its planner thread, which subscribes to the room on a node of its own.
    pub fn new(op: Operator, truth: Inbox<SimTruth>, link: Inbox<LinkStatus>, ipc: &IpcConfig, indicator: Indicator) -> std::io::Result<Self> {
        let (requests, req_rx) = offthread::lane::<PlanRequest>(4);
        let (plan_tx, plans) = crossbeam_channel::bounded::<Plan>(4);
        let ipc = ipc.clone();
        let planner = offthread::spawn("operator-planner", Duration::from_millis(20), move || PlannerThread::open(&ipc, req_rx, plan_tx))?;
        Ok(Self { op, truth, link, requests, plans, planner: Some(planner), indicator })
    }
}

impl StylusSource for OperatorSource {
    fn sample(&mut self, t_s: f64) -> ([f64; 6], u32) {
        let now = shm_types::now_ns();
        if let Some(t) = self.truth.poll(now) {
            self.op.perceive(t_s, &t);
        }
        if let Some(l) = self.link.poll(now) {
            self.op.see_link(if l.up == 1 { l.rtt_ms * 1e-3 } else { 0.0 });
        }
        if let Some(r) = self.op.take_request() {
            // a full lane drops it: the operator asks again when no answer comes
            self.requests.push(r);
        }
        while let Ok(p) = self.plans.try_recv() {
            self.op.accept(&p);
        }
        self.op.see_engagement(self.indicator.get());
        self.op.sample(t_s)
    }

    fn feel(&mut self, f: [f64; 3]) {
        self.op.feel(f)
    }

    fn hand(&self) -> haptic_driver::script::Hand {
        self.op.hand()
    }

    fn finished(&self) -> bool {
        self.op.finished()
    }

    fn report(&self) -> Option<serde_json::Value> {
        let truth = self.truth.counts();
        Some(json!({
            "phase": format!("{:?}", self.op.phase()),
            "gave_up": self.op.gave_up(),
            "slips": self.op.slips,
            "presses_first": self.op.presses[0],
            "presses_second": self.op.presses[1],
            "truth_received": truth.received,
            "truth_rejected": truth.rejected,
            "plan_requests_dropped": self.requests.dropped(),
        }))
    }
}

impl Drop for OperatorSource {
    fn drop(&mut self) {
        // hanging up the request lane ends the planner thread
        let (dead, _) = offthread::lane::<PlanRequest>(1);
        drop(std::mem::replace(&mut self.requests, dead));
        if let Some(h) = self.planner.take() {
            let _ = h.join();
        }
    }
}

#[derive(Debug, Default)]
struct PlannerSummary;

/// The planner's side: the newest room (a planner is built again when the room changes) and
/// the newest request, answered once there is a room.
struct PlannerThread {
    room_in: Option<Inbox<SimRoom>>,
    _ipc: Option<Ipc>,
    room: Option<SimRoom>,
    planner: Option<Planner>,
    pending: Option<PlanRequest>,
    requests: Receiver<PlanRequest>,
    plans: crossbeam_channel::Sender<Plan>,
}

impl PlannerThread {
    fn open(ipc: &IpcConfig, requests: Receiver<PlanRequest>, plans: crossbeam_channel::Sender<Plan>) -> Self {
        let node =
            Ipc::open_cfg(ipc, "haptic-driver-planner").map_err(|e| tracing::warn!("operator planner: cannot open shared memory ({e:#}): no routes")).ok();
        let room_in = node.as_ref().and_then(|n| match n.subscriber(&n.names.sim_room()) {
            Ok(s) => Some(Inbox::new(s)),
            Err(e) => {
                tracing::warn!("operator planner: cannot subscribe to sim/room ({e:#}): no routes");
                None
            }
        });
        Self { room_in, _ipc: node, room: None, planner: None, pending: None, requests, plans }
    }
}

/// The room without its stamp, to tell a changed room from the same one sent again.
fn same_room(a: &SimRoom, b: &SimRoom) -> bool {
    SimRoom { seq: 0, stamp_ns: 0, ..*a } == SimRoom { seq: 0, stamp_ns: 0, ..*b }
}

impl Companion for PlannerThread {
    type Summary = PlannerSummary;

    fn pump(&mut self) -> bool {
        if let Some(r) = self.room_in.as_mut().and_then(|i| i.poll(shm_types::now_ns())) {
            if !self.room.as_ref().is_some_and(|old| same_room(old, &r)) {
                tracing::info!(edges = r.n_segments, circles = r.n_circles, "operator planner: room seen");
                self.planner = Some(Planner::new(&r));
                self.room = Some(r);
            }
        }
        let closed = offthread::drain(&self.requests.clone(), |r| self.pending = Some(r));
        if let (Some(p), Some(r)) = (self.planner.as_mut(), self.pending) {
            let plan = p.plan(&r);
            self.pending = None;
            let _ = self.plans.try_send(plan);
        }
        closed
    }

    fn finish(self) -> PlannerSummary {
        PlannerSummary
    }
}
