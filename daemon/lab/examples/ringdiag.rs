//! Where the feel meter's ringing comes from (contact stretches, ξ_h > 0.5): for every window
//! that rings, which axis rings, whether the command F_e already rang (or only the force the
//! device rendered, its damper included), whether its contact part or its virtual fields rang,
//! and whether the contact model came or went in it. One lockstep run over a link of `RTT` ms
//! (jitter ±10 % of the one-way delay, 1 % loss, as `task-report --rtt-ms`):
//! `RTT=300 OP=i REP=k cargo run --release -p teleop-lab --example ringdiag -- CASE [WORLD.toml]`;
//! `DUMP=file.csv` writes every contact tick (columns in its first line) and prints where each
//! ringing window ended.
use haptic_driver::feel::{FeelMeter, CONTACT_XI_H};
use std::collections::BTreeMap;
use teleop_lab::lockstep::{run_task_over, Link};
use teleop_link::model::LinkParams;

#[path = "support/run.rs"]
mod run;
use run::{env, SEED};

fn main() {
    let (case, s, world, (i, k)) = run::setup();
    let rtt: f64 = env("RTT", "0").parse().unwrap();
    let link = Link::new(LinkParams::from_rtt_ms(rtt, rtt * 0.5 * 0.1, 0.01).unwrap(), SEED ^ (i << 32) ^ (k << 16) ^ 0x5eed);
    let rate = 1000.0;
    let dt = 1.0 / rate;
    // meters fed side by side, so that their windows line up: the rendered force whole and per
    // axis, the command, its contact part, its virtual fields
    let names = ["rendered", "x", "y", "z", "F_e", "contact", "virtual"];
    let mut m: Vec<FeelMeter> = names.iter().map(|_| FeelMeter::new(rate)).collect();
    let mut rang = vec![0u64; names.len()];
    // per phase: windows rung, and of them: per meter also rung, the model came or went
    let mut by: BTreeMap<String, (u64, Vec<u64>, u64)> = BTreeMap::new();
    let (mut model_was, mut toggles, mut phase_in_window) = (false, 0u64, String::new());
    let mut dump = std::env::var("DUMP").ok().map(|p| std::io::BufWriter::new(std::fs::File::create(p).unwrap()));
    if let Some(w) = dump.as_mut() {
        use std::io::Write;
        let _ = writeln!(w, "t_s,phase,xi_h,px,py,pz,fe_x,fe_y,fe_z,r_x,r_y,r_z");
    }
    let r = run_task_over(&s, world, 600.0, link, |t| {
        if let (Some(w), true) = (dump.as_mut(), t.xi.xi_h > CONTACT_XI_H) {
            use std::io::Write;
            let (p, f, r) = (t.stylus.p_m, t.f_e, t.rendered);
            let _ = writeln!(
                w,
                "{:.3},{:?},{:.3},{:.4},{:.4},{:.4},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3}",
                t.t, t.phase, t.xi.xi_h, p[0], p[1], p[2], f[0], f[1], f[2], r[0], r[1], r[2]
            );
        }
        let model = t.contact_surface[3] > 0.0;
        if t.xi.xi_h > CONTACT_XI_H && model != model_was {
            toggles += 1;
        }
        model_was = model;
        if t.xi.xi_h > CONTACT_XI_H {
            phase_in_window = format!("{:?}", t.phase);
        }
        let virt = [t.f_e[0] - t.f_contact[0], t.f_e[1] - t.f_contact[1], t.f_e[2] - t.f_contact[2]];
        let r = t.rendered;
        let feeds = [r, [r[0], 0.0, 0.0], [0.0, r[1], 0.0], [0.0, 0.0, r[2]], t.f_e, t.f_contact, virt];
        let before = m[0].closed().windows;
        for (mi, f) in m.iter_mut().zip(feeds) {
            mi.tick(dt, f, t.xi.xi_h);
        }
        if m[0].closed().windows != before {
            let now: Vec<u64> = m.iter().map(|mi| mi.closed().ringing_windows).collect();
            if now[0] > rang[0] {
                if dump.is_some() {
                    println!("  a window rang, closed at t = {:.3} s", t.t);
                }
                let e = by.entry(phase_in_window.clone()).or_insert((0, vec![0; names.len()], 0));
                e.0 += 1;
                for (j, (a, b)) in now.iter().zip(&rang).enumerate() {
                    e.1[j] += (a > b) as u64;
                }
                e.2 += (toggles > 0) as u64;
            }
            rang = now;
            toggles = 0;
        }
    })
    .unwrap();
    let f = &r.summary.feel;
    println!(
        "{} @ {rtt} ms op {i} rep {k}: completed {} T {:.1} contact {:.1} s ringing {:.1} % ({} of {} windows)",
        case.name(),
        r.summary.completed,
        r.summary.t_task_s,
        f.contact_s,
        100.0 * f.ringing_share,
        m[0].closed().ringing_windows,
        m[0].closed().windows
    );
    for (ph, (n, also, tog)) in &by {
        let also: Vec<String> = names.iter().zip(also).skip(1).map(|(nm, c)| format!("{nm} {c}")).collect();
        println!("  {ph:<14} rang {n}: {} ; model came/went in {tog}", also.join(", "));
    }
}
