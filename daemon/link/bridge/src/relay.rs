//! The emulated link in user space (this kernel has no netem): a UDP relay between the two
//! bridges' QUIC sockets that delays, jitters and drops each datagram by
//! [`teleop_link::model::LinkModel`], a model per direction. It stops by itself after
//! `--seconds`, on SIGTERM or SIGINT, and when its parent dies.

use anyhow::{Context, Result};
use crossbeam_channel::{bounded, Receiver, Sender, TrySendError};
use serde::Serialize;
use shm_types::now_ns;
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use teleop_link::model::{LinkModel, LinkParams};

/// datagrams in flight per direction: 700 ms at a few thousand packets a second
const IN_FLIGHT: usize = 16_384;
const POLL: Duration = Duration::from_millis(100);

#[derive(Debug, Default, Serialize)]
pub struct DirectionStats {
    pub passed: u64,
    /// dropped by the model's loss
    pub lost: u64,
    /// dropped because too many were in flight
    pub overflow: u64,
    pub bytes: u64,
}

#[derive(Default)]
struct Counts {
    passed: AtomicU64,
    lost: AtomicU64,
    overflow: AtomicU64,
    bytes: AtomicU64,
}

impl Counts {
    fn stats(&self) -> DirectionStats {
        DirectionStats {
            passed: self.passed.load(Ordering::Relaxed),
            lost: self.lost.load(Ordering::Relaxed),
            overflow: self.overflow.load(Ordering::Relaxed),
            bytes: self.bytes.load(Ordering::Relaxed),
        }
    }
}

#[derive(Debug, Serialize)]
pub struct PairStats {
    pub listen: String,
    pub to: String,
    /// from the connecting side (the operator's) to the listening one (the robot's)
    pub up: DirectionStats,
    pub down: DirectionStats,
}

type Packet = (u64, Vec<u8>);

fn receive(sock: &UdpSocket, mut model: LinkModel, tx: Sender<Packet>, counts: &Counts, peer: Option<&Mutex<Option<SocketAddr>>>, stop: &dyn Fn() -> bool) {
    let mut buf = vec![0u8; 65_536];
    while !stop() {
        let (n, from) = match sock.recv_from(&mut buf) {
            Ok(x) => x,
            Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => continue,
            Err(_) => continue,
        };
        if let Some(p) = peer {
            *p.lock().expect("peer lock") = Some(from);
        }
        let Some(due) = model.schedule(now_ns()) else {
            counts.lost.fetch_add(1, Ordering::Relaxed);
            continue;
        };
        match tx.try_send((due, buf[..n].to_vec())) {
            Ok(()) => {}
            Err(TrySendError::Full(_)) => {
                counts.overflow.fetch_add(1, Ordering::Relaxed);
            }
            Err(TrySendError::Disconnected(_)) => return,
        }
    }
}

fn deliver(sock: &UdpSocket, rx: Receiver<Packet>, to: &dyn Fn() -> Option<SocketAddr>, counts: &Counts, stop: &dyn Fn() -> bool) {
    while !stop() {
        let Ok((due, bytes)) = rx.recv_timeout(POLL) else { continue };
        let now = now_ns();
        if due > now {
            std::thread::sleep(Duration::from_nanos(due - now));
        }
        if let Some(addr) = to() {
            if sock.send_to(&bytes, addr).is_ok() {
                counts.passed.fetch_add(1, Ordering::Relaxed);
                counts.bytes.fetch_add(bytes.len() as u64, Ordering::Relaxed);
            }
        }
    }
}

/// Relays every `(listen, to)` pair until `stop()`; returns what passed each way.
pub fn run(pairs: &[(SocketAddr, SocketAddr)], p: LinkParams, seed: u64, stop: &(dyn Fn() -> bool + Sync)) -> Result<Vec<PairStats>> {
    let mut out = Vec::new();
    std::thread::scope(|s| -> Result<()> {
        let mut all = Vec::new();
        for (i, (listen, to)) in pairs.iter().enumerate() {
            let near = UdpSocket::bind(listen).with_context(|| format!("relay: binding {listen}"))?;
            let far_bind: SocketAddr = if to.is_ipv4() { "0.0.0.0:0".parse()? } else { "[::]:0".parse()? };
            let far = UdpSocket::bind(far_bind)?;
            near.set_read_timeout(Some(POLL))?;
            far.set_read_timeout(Some(POLL))?;
            let (near, far) = (Arc::new(near), Arc::new(far));
            let (up, down) = (Arc::new(Counts::default()), Arc::new(Counts::default()));
            let peer = Arc::new(Mutex::new(None::<SocketAddr>));
            let (utx, urx) = bounded::<Packet>(IN_FLIGHT);
            let (dtx, drx) = bounded::<Packet>(IN_FLIGHT);
            let seed = seed.wrapping_add(2 * i as u64);
            {
                let (near, up, peer) = (near.clone(), up.clone(), peer.clone());
                s.spawn(move || receive(&near, LinkModel::new(p, seed), utx, &up, Some(&peer), stop));
            }
            {
                let (far, up, to) = (far.clone(), up.clone(), *to);
                s.spawn(move || deliver(&far, urx, &|| Some(to), &up, stop));
            }
            {
                let (far, down) = (far.clone(), down.clone());
                s.spawn(move || receive(&far, LinkModel::new(p, seed + 1), dtx, &down, None, stop));
            }
            {
                let (near, down, peer) = (near.clone(), down.clone(), peer.clone());
                s.spawn(move || deliver(&near, drx, &|| *peer.lock().expect("peer lock"), &down, stop));
            }
            all.push((listen.to_string(), to.to_string(), up, down));
        }
        tracing::info!(
            "relay up: {} pair(s), one-way {:.1} ms ± {:.1} ms, loss {:.2} %",
            pairs.len(),
            p.delay_ns as f64 * 1e-6,
            p.jitter_ns as f64 * 1e-6,
            p.loss * 100.0
        );
        // the scope joins the threads once stop() turns true
        while !stop() {
            std::thread::sleep(POLL);
        }
        for (listen, to, up, down) in all {
            out.push(PairStats { listen, to, up: up.stats(), down: down.stats() });
        }
        Ok(())
    })?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicBool;

    #[test]
    fn datagrams_cross_both_ways_delayed_and_the_relay_stops_by_itself() {
        let server = UdpSocket::bind("127.0.0.1:0").unwrap();
        let to = server.local_addr().unwrap();
        let listen: SocketAddr = {
            let probe = UdpSocket::bind("127.0.0.1:0").unwrap();
            probe.local_addr().unwrap()
        };
        let done = AtomicBool::new(false);
        let p = LinkParams { delay_ns: 30_000_000, jitter_ns: 0, loss: 0.0 };
        std::thread::scope(|s| {
            let relay = s.spawn(|| run(&[(listen, to)], p, 1, &|| done.load(Ordering::Relaxed)).unwrap());
            std::thread::sleep(Duration::from_millis(100));
            let client = UdpSocket::bind("127.0.0.1:0").unwrap();
            client.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
            server.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
            let t0 = now_ns();
            client.send_to(b"ping", listen).unwrap();
            let mut buf = [0u8; 16];
            let (n, relay_addr) = server.recv_from(&mut buf).unwrap();
            let up = now_ns() - t0;
            assert_eq!(&buf[..n], b"ping");
            server.send_to(b"pong", relay_addr).unwrap();
            let (n, from) = client.recv_from(&mut buf).unwrap();
            let rtt = now_ns() - t0;
            assert_eq!((&buf[..n], from), (&b"pong"[..], listen));
            assert!(up >= 30_000_000 && rtt >= 60_000_000, "one way {up} ns, round trip {rtt} ns");
            done.store(true, Ordering::Relaxed);
            let stats = relay.join().unwrap();
            assert_eq!((stats[0].up.passed, stats[0].down.passed), (1, 1));
        });
    }
}
