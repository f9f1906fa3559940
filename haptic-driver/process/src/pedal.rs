//! The foot pedal's reader: a thread that reads the Linux input device (evdev `struct
//! input_event`s) and keeps the pedal's state in a [`PedalLink`] the loop reads lock-free. A
//! device that is missing, or goes away while running, sets `Lost` (the robot stops) and says
//! so once, until it is back; the thread tries again every second.

use haptic_driver::engage::{pedal_event, Pedal, PedalLink, INPUT_EVENT_BYTES};
use std::io::Read;
use std::path::PathBuf;
use std::time::Duration;

/// Starts the reader of `path` (`key` 0: any key) on a thread of its own.
pub fn spawn(path: PathBuf, key: u16, link: PedalLink) -> std::io::Result<std::thread::JoinHandle<()>> {
    link.set(Pedal::Lost);
    std::thread::Builder::new().name("pedal".into()).spawn(move || {
        let mut said = false;
        while !shm_types::process::stop_requested() {
            match std::fs::File::open(&path) {
                Err(e) => {
                    if !said {
                        tracing::error!("pedal {}: {e}: the robot holds until the pedal is back", path.display());
                        said = true;
                    }
                    link.set(Pedal::Lost);
                    std::thread::sleep(Duration::from_secs(1));
                }
                Ok(mut f) => {
                    if said {
                        tracing::info!("pedal {} is back", path.display());
                    }
                    // (up until it says otherwise: a deadman not yet pressed holds the robot)
                    link.set(Pedal::Up);
                    let mut buf = [0u8; INPUT_EVENT_BYTES];
                    let why = loop {
                        match f.read_exact(&mut buf) {
                            Ok(()) => {
                                if let Some(down) = pedal_event(&buf, key) {
                                    link.set(if down { Pedal::Down } else { Pedal::Up });
                                }
                            }
                            Err(e) => break e,
                        }
                    };
                    link.set(Pedal::Lost);
                    tracing::error!("pedal {}: {why}: the robot holds until the pedal is back", path.display());
                    said = true;
                    std::thread::sleep(Duration::from_secs(1));
                }
            }
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use haptic_driver::engage::EV_KEY;
    use std::io::Write;
    use std::time::Instant;

    fn wait(link: &PedalLink, want: Pedal) -> bool {
        let end = Instant::now() + Duration::from_secs(5);
        while Instant::now() < end {
            if link.get() == want {
                return true;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        false
    }

    fn event(code: u16, value: i32) -> [u8; INPUT_EVENT_BYTES] {
        let mut b = [0u8; INPUT_EVENT_BYTES];
        b[16..18].copy_from_slice(&EV_KEY.to_ne_bytes());
        b[18..20].copy_from_slice(&code.to_ne_bytes());
        b[20..24].copy_from_slice(&value.to_ne_bytes());
        b
    }

    #[test]
    fn the_reader_follows_the_pedal_and_a_missing_or_vanished_device_reads_lost() {
        // a FIFO stands in for the device node: the same reads of input_event records
        let dir = std::env::temp_dir().join(format!("pedal-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let node = dir.join("event-pedal");
        let _ = std::fs::remove_file(&node);
        let link = PedalLink::default();
        spawn(node.clone(), 48, link.clone()).unwrap();
        // configured but missing: lost
        std::thread::sleep(Duration::from_millis(50));
        assert_eq!(link.get(), Pedal::Lost);
        let c = std::ffi::CString::new(node.as_os_str().as_encoded_bytes()).unwrap();
        // SAFETY: a valid C path.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
        // the reader finds it within its second of retry once a writer holds it open
        let mut w = std::fs::OpenOptions::new().write(true).open(&node).unwrap();
        assert!(wait(&link, Pedal::Up), "found: up until pressed");
        w.write_all(&event(48, 1)).unwrap();
        assert!(wait(&link, Pedal::Down), "pressed");
        // another key is not the pedal's
        w.write_all(&event(30, 0)).unwrap();
        w.write_all(&event(48, 0)).unwrap();
        assert!(wait(&link, Pedal::Up), "let go");
        w.write_all(&event(48, 1)).unwrap();
        assert!(wait(&link, Pedal::Down));
        // the device goes away while pressed: lost, not down
        drop(w);
        assert!(wait(&link, Pedal::Lost), "vanished");
        std::fs::remove_dir_all(&dir).ok();
    }
}
