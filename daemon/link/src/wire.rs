//! What travels on the link: one frame per sample, a small header before the sample's own bytes.
//!
//! ```text
//! 0   u32  magic "TLK1"
//! 4   u16  wire version
//! 6   u16  channel (`Channel`)
//! 8   u32  layout: FNV-1a of the sample type's iceoryx2 type name (`teleop_RobotCommand_v2`)
//! 12  u32  payload length, bytes
//! 16  u64  sent: the sending bridge's host clock (CLOCK_MONOTONIC there), ns
//! 24  u64  frame number on this channel, from 1 (a gap is a frame lost on the way)
//! 32  ..   the sample, `#[repr(C)]` as in shared memory, trailing zero bytes left off
//! ```
//!
//! The laser's scan is the exception: its ranges go as millimetres in a u16 each, a quarter
//! of their f64 bytes ([`Plain::put`]). It is the largest sample by far (682 beams: 5.5 kB as
//! f64, five QUIC datagrams), and a lossy long link carries only a few kB per round trip. The
//! scanner's own accuracy (±10 mm for the URG-04LX) is twenty times the 0.5 mm lost.
//!
//! Both stations must share byte order and alignment rules (little-endian x86-64 or aarch64):
//! the layout hash catches a changed struct, not a foreign ABI. A frame whose checks fail is
//! rejected and counted by the receiver; nothing of it reaches iceoryx2.

use crate::channels::Channel;

pub const MAGIC: u32 = u32::from_le_bytes(*b"TLK1");
pub const WIRE_VERSION: u16 = 1;
pub const HEADER: usize = 32;

/// FNV-1a (32 bit) of a type name: the layout version every frame carries.
pub const fn layout_hash(name: &str) -> u32 {
    let b = name.as_bytes();
    let mut h: u32 = 0x811c_9dc5;
    let mut i = 0;
    while i < b.len() {
        h ^= b[i] as u32;
        h = h.wrapping_mul(0x0100_0193);
        i += 1;
    }
    h
}

/// A sample type that may travel as its raw bytes: `#[repr(C)]`, no pointers, and every bit
/// pattern a valid value (numbers and byte arrays only).
///
/// # Safety
/// Implement only for types meeting the above; [`decode`] builds values from untrusted bytes.
pub unsafe trait Plain: Copy + 'static {
    /// iceoryx2's type name, which carries the layout version
    const TYPE_NAME: &'static str;
    const LAYOUT: u32 = layout_hash(Self::TYPE_NAME);
    /// a value with every byte zero
    fn zeroed() -> Self {
        // SAFETY: every bit pattern is valid for a Plain type.
        unsafe { std::mem::zeroed() }
    }
    /// Appends the payload: the sample's bytes without their zero tail.
    fn put(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(trimmed(bytes_of(self)));
    }
    /// The sample of a payload [`Plain::put`] wrote; the bytes left off are zero.
    fn take(payload: &[u8]) -> Result<Self, Malformed> {
        if payload.len() > size_of::<Self>() {
            return Err(Malformed::Length);
        }
        let mut v = Self::zeroed();
        // SAFETY: the payload fits and any bytes make a valid Plain value.
        unsafe { std::ptr::copy_nonoverlapping(payload.as_ptr(), (&mut v as *mut Self).cast::<u8>(), payload.len()) };
        Ok(v)
    }
}

fn bytes_of<T: Plain>(v: &T) -> &[u8] {
    // SAFETY: a Plain value is plain bytes; reading them is always defined.
    unsafe { std::slice::from_raw_parts((v as *const T).cast::<u8>(), size_of::<T>()) }
}

fn trimmed(b: &[u8]) -> &[u8] {
    &b[..b.iter().rposition(|b| *b != 0).map_or(0, |i| i + 1)]
}

macro_rules! plain {
    ($($t:ty => $name:literal),* $(,)?) => {$(
        // SAFETY: repr(C) structs of f64, u64, u32 and u8 (arrays), checked by shm-types' layout test.
        unsafe impl Plain for $t { const TYPE_NAME: &'static str = $name; }
    )*};
}
/// A bridge's clock probe: its host time when sent (t1).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[repr(C)]
pub struct Ping {
    pub t1: u64,
}

/// The answer: the probe's t1, and the answering host's time at receipt (t2) and reply (t3).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[repr(C)]
pub struct Pong {
    pub t1: u64,
    pub t2: u64,
    pub t3: u64,
}

plain!(
    Ping => "teleop_link_Ping_v1",
    Pong => "teleop_link_Pong_v1",
    shm_types::RobotCommand => "teleop_RobotCommand_v2",
    shm_types::RobotFeedback => "teleop_RobotFeedback_v3",
    shm_types::SimTruth => "teleop_SimTruth_v1",
    shm_types::SimWorld => "teleop_SimWorld_v1",
    shm_types::SimRoom => "teleop_SimRoom_v1",
);

/// where a scan's ranges begin; what comes before goes as it is
const SCAN_HEAD: usize = std::mem::offset_of!(shm_types::LaserScan, ranges);
/// the longest range in mm a u16 holds; a longer return saturates here (65 m, past any indoor
/// scanner's reach)
const MAX_MM: f64 = u16::MAX as f64;

// SAFETY: repr(C) of u64, u32 and f64 (arrays), checked by shm-types' layout test.
unsafe impl Plain for shm_types::LaserScan {
    const TYPE_NAME: &'static str = "teleop_LaserScan_v1";
    // another wire form than the shared memory's: its own layout number
    const LAYOUT: u32 = layout_hash("teleop_LaserScan_v1/mm16");

    fn put(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&bytes_of(self)[..SCAN_HEAD]);
        for r in self.ranges() {
            out.extend_from_slice(&((r * 1e3).round().clamp(0.0, MAX_MM) as u16).to_le_bytes());
        }
    }

    fn take(payload: &[u8]) -> Result<Self, Malformed> {
        let (head, mm) = payload.split_at_checked(SCAN_HEAD).ok_or(Malformed::Length)?;
        let mut s = Self::zeroed();
        // SAFETY: `head` is exactly the bytes before `ranges`, and any bytes are valid there.
        unsafe { std::ptr::copy_nonoverlapping(head.as_ptr(), (&mut s as *mut Self).cast::<u8>(), SCAN_HEAD) };
        if mm.len() % 2 != 0 || mm.len() / 2 != s.beams as usize || s.beams as usize > Self::MAX_BEAMS {
            return Err(Malformed::Length);
        }
        for (r, b) in s.ranges.iter_mut().zip(mm.chunks_exact(2)) {
            *r = u16::from_le_bytes([b[0], b[1]]) as f64 / 1e3;
        }
        Ok(s)
    }
}

/// Why a frame was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Malformed {
    Short,
    Magic,
    Version(u16),
    Channel(u16),
    /// the channel is known but its layout differs (a peer built against another struct)
    Layout,
    Length,
}

impl std::fmt::Display for Malformed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Malformed::Short => write!(f, "frame shorter than its header"),
            Malformed::Magic => write!(f, "not a teleop-link frame"),
            Malformed::Version(v) => write!(f, "wire version {v}, this bridge speaks {WIRE_VERSION}"),
            Malformed::Channel(c) => write!(f, "unknown channel {c}"),
            Malformed::Layout => write!(f, "sample layout differs from this build's"),
            Malformed::Length => write!(f, "payload longer than the sample"),
        }
    }
}

/// The header of a frame that passed the structural checks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Header {
    pub channel: Channel,
    pub layout: u32,
    pub len: usize,
    pub sent_ns: u64,
    pub frame: u64,
}

/// Writes `sample` as a frame into `out` (cleared first; its capacity is reused).
pub fn encode<T: Plain>(out: &mut Vec<u8>, channel: Channel, sent_ns: u64, frame: u64, sample: &T) {
    out.clear();
    out.extend_from_slice(&MAGIC.to_le_bytes());
    out.extend_from_slice(&WIRE_VERSION.to_le_bytes());
    out.extend_from_slice(&(channel as u16).to_le_bytes());
    out.extend_from_slice(&T::LAYOUT.to_le_bytes());
    out.extend_from_slice(&0u32.to_le_bytes());
    out.extend_from_slice(&sent_ns.to_le_bytes());
    out.extend_from_slice(&frame.to_le_bytes());
    sample.put(out);
    let len = (out.len() - HEADER) as u32;
    out[12..16].copy_from_slice(&len.to_le_bytes());
}

fn u16_at(b: &[u8], i: usize) -> u16 {
    u16::from_le_bytes([b[i], b[i + 1]])
}
fn u32_at(b: &[u8], i: usize) -> u32 {
    u32::from_le_bytes(b[i..i + 4].try_into().expect("4 bytes"))
}
fn u64_at(b: &[u8], i: usize) -> u64 {
    u64::from_le_bytes(b[i..i + 8].try_into().expect("8 bytes"))
}

/// The header's structural checks: magic, version, a known channel, a length that fits.
pub fn header(frame: &[u8]) -> Result<Header, Malformed> {
    if frame.len() < HEADER {
        return Err(Malformed::Short);
    }
    if u32_at(frame, 0) != MAGIC {
        return Err(Malformed::Magic);
    }
    let version = u16_at(frame, 4);
    if version != WIRE_VERSION {
        return Err(Malformed::Version(version));
    }
    let code = u16_at(frame, 6);
    let channel = Channel::from_u16(code).ok_or(Malformed::Channel(code))?;
    let len = u32_at(frame, 12) as usize;
    if frame.len() != HEADER + len {
        return Err(Malformed::Length);
    }
    Ok(Header { channel, layout: u32_at(frame, 8), len, sent_ns: u64_at(frame, 16), frame: u64_at(frame, 24) })
}

/// The sample of a frame whose header names `T`'s layout.
pub fn decode<T: Plain>(frame: &[u8], h: &Header) -> Result<T, Malformed> {
    if h.layout != T::LAYOUT {
        return Err(Malformed::Layout);
    }
    T::take(&frame[HEADER..HEADER + h.len])
}

#[cfg(test)]
mod tests {
    use super::*;
    use shm_types::{LaserScan, RobotCommand};

    #[test]
    fn the_layout_hash_is_the_type_names_and_matches_iceoryx2s() {
        // SAFETY: type_name only reads a string constant.
        let name = unsafe { <RobotCommand as iceoryx2::prelude::ZeroCopySend>::type_name() };
        assert_eq!(name, RobotCommand::TYPE_NAME);
        let name = unsafe { <LaserScan as iceoryx2::prelude::ZeroCopySend>::type_name() };
        assert_eq!(name, LaserScan::TYPE_NAME);
        assert_ne!(RobotCommand::LAYOUT, layout_hash("teleop_RobotCommand_v1"));
        assert_eq!(layout_hash(""), 0x811c_9dc5);
        assert_eq!(layout_hash("a"), 0xe40c_292c);
    }

    #[test]
    fn a_sample_survives_the_trip_and_its_zero_tail_stays_home() {
        let cmd = RobotCommand { seq: 7, eta: [0.5, -0.25], ..Default::default() };
        let mut buf = Vec::new();
        encode(&mut buf, Channel::RobotCommand, 42, 9, &cmd);
        assert!(buf.len() < HEADER + 72, "the zero tail (ξ, gripper, …) is not sent ({} bytes)", buf.len());
        let h = header(&buf).unwrap();
        assert_eq!((h.channel, h.sent_ns, h.frame), (Channel::RobotCommand, 42, 9));
        assert_eq!(decode::<RobotCommand>(&buf, &h).unwrap(), cmd);
    }

    #[test]
    fn a_scan_travels_in_millimetres_and_a_wrong_beam_count_is_refused() {
        let mut scan = LaserScan { seq: 7, beams: 4, angle_increment: 0.006, mount: [0.3, 0.0, 0.0], ..Default::default() };
        scan.ranges[..4].copy_from_slice(&[1.23449, 0.0, 5.6, 80.0]);
        let mut buf = Vec::new();
        encode(&mut buf, Channel::Laser, 42, 9, &scan);
        assert_eq!(buf.len(), HEADER + SCAN_HEAD + 4 * 2, "a u16 per beam");
        let h = header(&buf).unwrap();
        let back: LaserScan = decode(&buf, &h).unwrap();
        assert_eq!((back.seq, back.beams, back.angle_increment, back.mount), (7, 4, 0.006, [0.3, 0.0, 0.0]));
        assert_eq!(&back.ranges[..5], &[1.234, 0.0, 5.6, 65.535, 0.0], "rounded to mm, 0 (no return) kept, saturated");
        // 682 beams: 1.4 kB on the wire instead of 5.5 kB
        let full = LaserScan { beams: 682, ranges: [2.5; LaserScan::MAX_BEAMS], ..Default::default() };
        encode(&mut buf, Channel::Laser, 1, 1, &full);
        assert_eq!(buf.len(), HEADER + SCAN_HEAD + 1364);
        // a payload whose beam count disagrees with its header
        let mut bad = buf.clone();
        bad.truncate(bad.len() - 2);
        let n = (bad.len() - HEADER) as u32;
        bad[12..16].copy_from_slice(&n.to_le_bytes());
        assert_eq!(decode::<LaserScan>(&bad, &header(&bad).unwrap()).unwrap_err(), Malformed::Length);
        let mut odd = buf.clone();
        odd.push(1);
        let n = (odd.len() - HEADER) as u32;
        odd[12..16].copy_from_slice(&n.to_le_bytes());
        assert_eq!(decode::<LaserScan>(&odd, &header(&odd).unwrap()).unwrap_err(), Malformed::Length);
    }

    #[test]
    fn damaged_frames_are_named() {
        let mut buf = Vec::new();
        encode(&mut buf, Channel::RobotCommand, 1, 1, &RobotCommand { seq: 1, ..Default::default() });
        assert_eq!(header(&buf[..10]), Err(Malformed::Short));
        let mut b = buf.clone();
        b[0] ^= 1;
        assert_eq!(header(&b), Err(Malformed::Magic));
        let mut b = buf.clone();
        b[4] = 9;
        assert_eq!(header(&b), Err(Malformed::Version(9)));
        let mut b = buf.clone();
        b[6] = 200;
        assert_eq!(header(&b), Err(Malformed::Channel(200)));
        let mut b = buf.clone();
        b.push(0);
        assert_eq!(header(&b), Err(Malformed::Length));
        let h = header(&buf).unwrap();
        assert_eq!(decode::<LaserScan>(&buf, &h).unwrap_err(), Malformed::Layout);
        let mut b = buf.clone();
        b[8] ^= 0xff;
        let h = header(&b).unwrap();
        assert_eq!(decode::<RobotCommand>(&b, &h).unwrap_err(), Malformed::Layout);
    }
}
