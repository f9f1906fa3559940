//! Where the feel meter's |F| ≥ 3 N comes from (contact stretches, ξ_h > 0.5), per operator phase:
//! how much of it the command F_e already had, the contact's share of |F_e| (the rest is the
//! virtual fields), how vertical it is, and how often the base was being driven. One lockstep run:
//! `OP=i REP=k cargo run --release -p teleop-lab --example strongdiag -- CASE [WORLD.toml]`;
//! `DUMP=file.csv` writes every tick (columns in its first line).
use std::collections::BTreeMap;
use teleop_lab::lockstep::run_task_with;

#[path = "support/run.rs"]
mod run;

fn main() {
    let (case, s, world, (i, k)) = run::setup();
    let dt = 1e-3;
    // per operator phase: contact s, strong s, of it with |F_e| ≥ 3 N, then over the strong
    // ticks: the contact's share of |F_e|, |F_z|/|F|, the base driven (|v| or |ω| > 0.02)
    let mut by: BTreeMap<String, [f64; 6]> = BTreeMap::new();
    let mut dump = std::env::var("DUMP").ok().map(|p| std::io::BufWriter::new(std::fs::File::create(p).unwrap()));
    if let Some(w) = dump.as_mut() {
        use std::io::Write;
        let _ = writeln!(w, "t_s,phase,xi_v,xi_h,px,py,pz,fe_x,fe_y,fe_z,f_contact_z,rendered_z,surface_k,v,omega,ee_minus_target_z");
    }
    let r = run_task_with(&s, world, 600.0, |t| {
        use std::io::Write;
        if let Some(w) = dump.as_mut() {
            let p = t.stylus.p_m;
            let _ = writeln!(
                w,
                "{:.3},{:?},{:.3},{:.3},{:.4},{:.4},{:.4},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3}",
                t.t,
                t.phase,
                t.xi.xi_v,
                t.xi.xi_h,
                p[0],
                p[1],
                p[2],
                t.f_e[0],
                t.f_e[1],
                t.f_e[2],
                t.f_contact[2],
                t.rendered[2],
                t.contact_surface[3],
                t.eta[0],
                t.eta[1],
                t.truth.ee[2] - t.truth.target[2]
            );
        }
        if t.xi.xi_h <= 0.5 {
            return;
        }
        let n = |v: &[f64; 3]| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        let e = by.entry(format!("{:?}", t.phase)).or_default();
        e[0] += dt;
        if n(&t.rendered) >= 3.0 {
            e[1] += dt;
            if n(&t.f_e) >= 3.0 {
                e[2] += dt;
            }
            e[3] += dt * n(&t.f_contact) / n(&t.f_e).max(1e-9);
            e[4] += dt * t.rendered[2].abs() / n(&t.rendered);
            e[5] += dt * (t.eta[0].abs() > 0.02 || t.eta[1].abs() > 0.02) as u8 as f64;
        }
    });
    let r = r.unwrap();
    let f = &r.summary.feel;
    println!(
        "{} op {i} rep {k}: completed {} T {:.1} contact {:.1} s strong {:.1} % ringing {:.1} %",
        case.name(),
        r.summary.completed,
        r.summary.t_task_s,
        f.contact_s,
        100.0 * f.strong_share,
        100.0 * f.ringing_share
    );
    for (ph, e) in &by {
        if e[1] > 0.0 {
            println!(
                "  {ph:<14} contact {:6.1} s strong {:5.2} s (|f_e|>=3 {:5.2}, contact share {:5.2}, z share {:.2}, base commanded {:.2})",
                e[0],
                e[1],
                e[2],
                e[3] / e[1],
                e[4] / e[1],
                e[5] / e[1]
            );
        } else {
            println!("  {ph:<14} contact {:6.1} s", e[0]);
        }
    }
}
