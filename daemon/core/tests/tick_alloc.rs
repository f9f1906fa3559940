//! The mapping loop's per-tick work — the core's step in every case, the recorded row, the
//! hand-over to the recorder thread on an off-thread lane — allocates nothing.

use shm_types::alloc_count::{allocations_in, Counting};
use shm_types::{buttons, DeviceStatus, RobotFeedback, StylusState};
use teleop_core::cases::Case;
use teleop_core::config::TeleopdConfig;
use teleop_core::mapper::Mapper;
use teleop_core::record::Row;

#[global_allocator]
static GLOBAL: Counting = Counting::system();

#[test]
fn a_tick_allocates_nothing() {
    for case in Case::ALL {
        let mut stack = TeleopdConfig::default();
        stack.mapping.case = case.config();
        let mut core = Mapper::new(&stack);
        let (tx, rx) = shm_types::offthread::lane::<Row>(16_384);
        let drain = std::thread::spawn(move || rx.iter().count());
        let mut now = 1_000_000_000u64;
        let mut tick = |i: u64, core: &mut Mapper| {
            now += 1_000_000;
            // every input state in turn: live, stylus gaps, feedback gaps, button presses
            let phase = i % 3000;
            if !(1000..1100).contains(&phase) {
                let s = StylusState {
                    seq: i + 1,
                    stamp_ns: now,
                    status: DeviceStatus::Ok as u32,
                    buttons: if i % 400 < 5 {
                        buttons::FIRST
                    } else if i % 700 < 5 {
                        buttons::SECOND
                    } else {
                        0
                    },
                    engagement: shm_types::Engagement::Engaged as u32,
                    _reserved: 0,
                    joints: [0.0; 6],
                    p_m: [0.05 * (i as f64 * 1e-3).sin(), 0.04, 0.0],
                    q_m: [0.3, 0.15, 0.05],
                };
                core.on_stylus(&s, now);
            }
            if i.is_multiple_of(10) && !(2000..2300).contains(&phase) {
                let f = RobotFeedback {
                    seq: i / 10 + 1,
                    stamp_ns: now,
                    d: 0.1 + (i % 2000) as f64 * 1e-3,
                    d_bo: [0.3, 0.1],
                    d_st: [0.1, 0.0, 0.05],
                    f_tou: [0.0, 0.0, -0.3],
                    ..Default::default()
                };
                core.on_feedback(&f, now);
            }
            let out = core.step(now);
            tx.push(Row::new(i as f64 * 1e-3, None, &out));
        };
        for i in 0..1000 {
            tick(i, &mut core);
        }
        let ((), n) = allocations_in(|| {
            for i in 1000..7000 {
                tick(i, &mut core);
            }
        });
        drop(tx);
        assert_eq!(drain.join().unwrap(), 7000);
        assert_eq!(n, 0, "{case:?}: {n} allocations in 6000 ticks");
    }
}
