//! Debouncing of the stylus's two buttons (`HD_CURRENT_BUTTONS` bit 0 and bit 1).

use serde::{Deserialize, Serialize};
use shm_types::{buttons, ConfigError};

/// `[haptic.buttons]`
///
/// ```toml
/// [haptic.buttons]
/// debounce_ticks = 5   # a bit must hold its new value this many consecutive ticks (5 ms at 1 kHz)
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ButtonParams {
    pub debounce_ticks: u32,
}

impl Default for ButtonParams {
    fn default() -> Self {
        Self { debounce_ticks: 5 }
    }
}

impl ButtonParams {
    pub fn validate(&self, key_prefix: &str) -> Result<(), ConfigError> {
        if self.debounce_ticks == 0 {
            return Err(ConfigError::new(format!("{key_prefix}.debounce_ticks"), "must be at least 1 (1 = no debouncing)"));
        }
        Ok(())
    }
}

const BITS: [u32; 2] = [buttons::FIRST, buttons::SECOND];

/// Each button bit takes a new value only after the raw input has shown it for `stable_ticks`
/// consecutive ticks; a single contrary tick restarts the count. Bits other than the two
/// buttons are ignored. Starts with both buttons released.
#[derive(Debug, Clone)]
pub struct Debouncer {
    stable_ticks: u32,
    state: u32,
    /// consecutive ticks on which the raw bit has differed from `state`
    counts: [u32; 2],
    changed: u32,
    /// raw changes that reverted before they were taken (switch bounce)
    pub flaps: u64,
}

impl Debouncer {
    /// `stable_ticks` 0 is taken as 1 (follow the raw input).
    pub fn new(stable_ticks: u32) -> Self {
        Self { stable_ticks: stable_ticks.max(1), state: 0, counts: [0; 2], changed: 0, flaps: 0 }
    }

    pub fn from_params(p: &ButtonParams) -> Self {
        Self::new(p.debounce_ticks)
    }

    /// One tick with the raw button word; returns the debounced bits.
    pub fn update(&mut self, raw: u32) -> u32 {
        self.changed = 0;
        for (count, bit) in self.counts.iter_mut().zip(BITS) {
            if (raw ^ self.state) & bit == 0 {
                if *count > 0 {
                    self.flaps += 1;
                }
                *count = 0;
                continue;
            }
            *count += 1;
            if *count >= self.stable_ticks {
                self.state ^= bit;
                self.changed |= bit;
                *count = 0;
            }
        }
        self.state
    }

    /// The debounced bits.
    pub fn state(&self) -> u32 {
        self.state
    }

    /// Bits that became pressed on the last update.
    pub fn pressed(&self) -> u32 {
        self.changed & self.state
    }

    /// Bits that became released on the last update.
    pub fn released(&self) -> u32 {
        self.changed & !self.state
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const B0: u32 = buttons::FIRST;
    const B1: u32 = buttons::SECOND;

    #[test]
    fn a_bit_changes_after_n_stable_ticks() {
        let mut d = Debouncer::new(5);
        for _ in 0..4 {
            assert_eq!(d.update(B0), 0);
        }
        assert_eq!(d.update(B0), B0);
        assert_eq!(d.pressed(), B0);
        assert_eq!(d.update(B0), B0);
        assert_eq!(d.pressed(), 0, "an edge is reported once");
        // release takes five ticks as well
        for _ in 0..4 {
            assert_eq!(d.update(0), B0);
        }
        assert_eq!(d.update(0), 0);
        assert_eq!(d.released(), B0);
    }

    #[test]
    fn bounces_restart_the_count() {
        let mut d = Debouncer::new(5);
        // pressed 4, bounce 1, pressed 4: never 5 in a row
        for raw in [B0, B0, B0, B0, 0, B0, B0, B0, B0] {
            assert_eq!(d.update(raw), 0);
        }
        assert_eq!(d.update(B0), B0);
    }

    #[test]
    fn the_two_bits_are_independent_and_other_bits_ignored() {
        let mut d = Debouncer::new(3);
        d.update(B0);
        d.update(B0);
        d.update(B0 | B1);
        assert_eq!(d.state(), B0);
        // bit 1 has been up for 2 ticks, bit 0 down for 1
        d.update(B1 | 0x100);
        assert_eq!(d.state(), B0);
        assert_eq!(d.update(B1 | 0x100), B0 | B1, "bit 1 after its 3rd tick");
        assert_eq!((d.pressed(), d.released()), (B1, 0));
        assert_eq!(d.update(B1 | 0x100), B1, "bit 0 released after its 3rd tick");
        assert_eq!((d.pressed(), d.released()), (0, B0));
    }

    #[test]
    fn one_tick_means_no_debouncing() {
        let mut d = Debouncer::new(1);
        assert_eq!(d.update(B1), B1);
        assert_eq!(d.update(0), 0);
        assert_eq!(Debouncer::new(0).update(B0), B0);
        assert_eq!(Debouncer::from_params(&ButtonParams::default()).stable_ticks, 5);
    }

    #[test]
    fn validate_rejects_zero() {
        assert_eq!(ButtonParams::default().validate("haptic.buttons"), Ok(()));
        let e = ButtonParams { debounce_ticks: 0 }.validate("haptic.buttons").unwrap_err();
        assert_eq!(e.key, "haptic.buttons.debounce_ticks");
        assert!(e.reason.contains("at least 1"));
    }
}
