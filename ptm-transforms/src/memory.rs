//! How much memory an effect's preparation may take, checked before it allocates.
//!
//! Effects that build buffers of the map's size (the unsharp-masking planes, sharpened normals,
//! environment colours) compute what they need from the map's dimensions first and refuse
//! with [`EffectError::OutOfMemory`] past the limit, instead of aborting the process on a failed
//! allocation half way. The limit is, in order: what the host set with [`set_limit`], the
//! `PTM_MEMORY_LIMIT` environment variable (bytes, with K, M, G, T or KiB, MiB, GiB, TiB), or
//! 80 % of the memory available now (Linux `/proc/meminfo`; no limit where that is unknown).

use std::sync::atomic::{AtomicU64, Ordering};

use crate::EffectError;

/// The environment variable that sets the limit.
pub const LIMIT_VARIABLE: &str = "PTM_MEMORY_LIMIT";

/// Set by the host; 0 means not set.
static LIMIT: AtomicU64 = AtomicU64::new(0);

/// Sets the limit for every later preparation (`None`: back to the variable or the default).
pub fn set_limit(bytes: Option<u64>) {
    LIMIT.store(bytes.unwrap_or(0), Ordering::Relaxed);
}

/// The limit in force now, in bytes.
pub fn limit() -> u64 {
    match LIMIT.load(Ordering::Relaxed) {
        0 => std::env::var(LIMIT_VARIABLE).ok().and_then(|v| parse_bytes(&v).ok()).unwrap_or_else(available),
        set => set,
    }
}

/// 80 % of the memory available now (Linux), or no limit where that is unknown.
pub fn available() -> u64 {
    let kib = std::fs::read_to_string("/proc/meminfo").ok().and_then(|text| {
        let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
        line.split_whitespace().nth(1)?.parse::<u64>().ok()
    });
    kib.map_or(u64::MAX, |kib| kib.saturating_mul(1024) / 5 * 4)
}

/// Refuses `needed` bytes for `what` of `effect` when they exceed `limit`.
pub fn check_within(effect: &str, what: &str, needed: u64, limit: u64) -> Result<(), EffectError> {
    if needed > limit {
        return Err(EffectError::OutOfMemory {
            effect: effect.to_owned(),
            what: what.to_owned(),
            needed: format_bytes(needed),
            limit: format_bytes(limit),
        });
    }
    Ok(())
}

/// [`check_within`] the limit in force ([`limit`]).
pub fn check(effect: &str, what: &str, needed: u64) -> Result<(), EffectError> {
    check_within(effect, what, needed, limit())
}

/// Bytes as text, decimal units (1.6 GB).
pub fn format_bytes(bytes: u64) -> String {
    let b = bytes as f64;
    match bytes {
        0..1_000 => format!("{bytes} B"),
        1_000..1_000_000 => format!("{:.1} kB", b / 1e3),
        1_000_000..1_000_000_000 => format!("{:.1} MB", b / 1e6),
        _ => format!("{:.2} GB", b / 1e9),
    }
}

/// Parses a byte count such as `600M`, `2G`, `1GiB` or `4096`.
pub fn parse_bytes(text: &str) -> Result<u64, String> {
    let trimmed = text.trim();
    let split = trimmed.find(|c: char| !(c.is_ascii_digit() || c == '.')).unwrap_or(trimmed.len());
    let (number, unit) = trimmed.split_at(split);
    let factor: f64 = match unit.trim().to_ascii_lowercase().as_str() {
        "" | "b" => 1.0,
        "k" | "kb" => 1e3,
        "m" | "mb" => 1e6,
        "g" | "gb" => 1e9,
        "t" | "tb" => 1e12,
        "kib" => 1024.0,
        "mib" => 1024f64.powi(2),
        "gib" => 1024f64.powi(3),
        "tib" => 1024f64.powi(4),
        _ => return Err(format!("'{text}': expected bytes such as 600M, 2G or 1GiB")),
    };
    let value: f64 = number.parse().map_err(|_| format!("'{text}': expected bytes such as 600M, 2G or 1GiB"))?;
    Ok((value * factor) as u64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_need_past_the_limit_is_refused_with_both_figures() {
        assert!(check_within("coefficient-usm", "high-pass planes", 1_000, 1_000).is_ok());
        let err = check_within("coefficient-usm", "high-pass planes", 1_610_612_736, 1_000_000_000).unwrap_err();
        let text = err.to_string();
        assert!(text.contains("coefficient-usm") && text.contains("1.61 GB") && text.contains("1.00 GB"), "{text}");
        assert!(text.contains(LIMIT_VARIABLE), "{text}");
    }

    #[test]
    fn byte_counts_parse_with_units() {
        assert_eq!(parse_bytes("600M"), Ok(600_000_000));
        assert_eq!(parse_bytes("1GiB"), Ok(1 << 30));
        assert_eq!(parse_bytes("2.5 G"), Ok(2_500_000_000));
        assert_eq!(parse_bytes(" 4096 "), Ok(4096));
        assert!(parse_bytes("lots").is_err() && parse_bytes("5 parsecs").is_err());
    }
}
