//! Snapshot payload: a [`QuantState`] delta-coded against a baseline the client acknowledged.
//!
//! Byte layout (`docs/protocol.md` has it with examples):
//!
//! ```text
//! payload  = version:u8(=1) flags:u8 (bit 0: coded against a baseline)
//!            kite_count:varint kite*  particle_count:varint particle*  sensor_count:varint sensor*
//! kite     = id:varint kind:u8 body
//!   kind 0 (full):      tails:varint word_count:varint  word_count x zigzag(word)
//!   kind 1 (changed):   mask: ceil(n/8) bytes, bit i (LSB first) set when word i changed,
//!                       then zigzag(target - baseline) for each set bit, in order
//!   kind 2 (unchanged): nothing; n and tails are the baseline kite's
//! particle = 3 x zigzag(difference from the previous particle; the first from 0)
//! sensor   = 3 x zigzag(position difference, its own chain)  3 x zigzag(direction)
//! ```
//!
//! Kites are listed in ascending id order; a kite of the baseline that is not listed is gone.
//! A kite absent from the baseline, or whose tails or word count changed, is sent full.
//! Decoding a payload against the baseline it was coded against gives exactly the target.
//!
//! Payload version 2 (protocol version 2, interest-managed snapshots) differs in three points:
//!
//! ```text
//! kite     = id_gap:varint kind:u8 body    id_gap: id minus the previous listed id (first: id)
//!   kind 3 (removed):   nothing; the baseline's kite is gone
//! ```
//!
//! and a kite of the baseline that is *not listed keeps its baseline state* (the server sends far
//! kites less often); only a `removed` record drops it. A keyframe lists every kite full.
//! A kite's words may also be the *coarse* form, the first [`crate::quant::word::LINE_INNER`]
//! words (no inner line points, no tails: far kites), see [`crate::quant`].

use crate::quant::{QuantKite, QuantState};
use crate::varint::{put_ivarint, put_uvarint, Reader};

/// Version byte that opens every payload of protocol version 1.
pub const PAYLOAD_VERSION: u8 = 1;
/// Version byte of protocol version 2's payloads: ids as gaps, absent kites kept, `removed`.
pub const PAYLOAD_VERSION_2: u8 = 2;
/// `flags` bit: the payload is coded against a baseline.
pub const FLAG_DELTA: u8 = 1;
pub const KIND_FULL: u8 = 0;
pub const KIND_CHANGED: u8 = 1;
pub const KIND_UNCHANGED: u8 = 2;
/// Payload version 2 only: the baseline's kite is gone.
pub const KIND_REMOVED: u8 = 3;

/// Largest word count a kite may declare; far above any real kite (a kite with 8 tails has
/// about 180 words), so a forged count is refused before it allocates.
pub const MAX_KITE_WORDS: u64 = 4096;

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DeltaError {
    #[error("payload ends early at byte {0}")]
    Truncated(usize),
    #[error("bad varint at byte {0}")]
    BadVarint(usize),
    #[error("payload version {0}, expected {PAYLOAD_VERSION} or {PAYLOAD_VERSION_2}")]
    Version(u8),
    #[error("unknown flags {0:#04x}")]
    Flags(u8),
    #[error("payload is a delta but no baseline was given")]
    MissingBaseline,
    #[error("count {count} at byte {at} exceeds what the payload can hold")]
    BadCount { at: usize, count: u64 },
    #[error("kite ids not strictly ascending at kite {0}")]
    KiteOrder(u32),
    #[error("kite {0} is coded against the baseline, which does not have it")]
    NotInBaseline(u32),
    #[error("unknown kite record kind {kind} for kite {id}")]
    Kind { id: u32, kind: u8 },
    #[error("a value out of range at byte {0}")]
    OutOfRange(usize),
    #[error("{0} bytes left over after the payload")]
    Trailing(usize),
}

/// Encodes `target` against `baseline` (a keyframe when `None`) in payload version 1.
pub fn encode(target: &QuantState, baseline: Option<&QuantState>) -> Vec<u8> {
    let mut kites: Vec<&QuantKite> = target.kites.iter().collect();
    kites.sort_by_key(|k| k.id);
    kites.dedup_by_key(|k| k.id);
    let base: Option<Vec<&QuantKite>> = baseline.map(|b| b.kites.iter().collect());
    encode_kites(
        PAYLOAD_VERSION,
        &kites,
        base.as_deref(),
        &target.wind_particles,
        &target.sensor_forces,
    )
}

/// [`encode`] of kite lists (ascending id order, no repeats) rather than whole states.
pub fn encode_v1(
    target: &[&QuantKite],
    baseline: Option<&[&QuantKite]>,
    wind_particles: &[[i32; 3]],
    sensor_forces: &[([i32; 3], [i32; 3])],
) -> Vec<u8> {
    encode_kites(
        PAYLOAD_VERSION,
        target,
        baseline,
        wind_particles,
        sensor_forces,
    )
}

/// Encodes in payload version 2 (kites of `baseline` not listed are kept; pointer-equal or
/// equal kites are not listed; kites of `baseline` missing from `target` are `removed`).
/// Both kite lists in ascending id order, without repeats.
pub fn encode_v2(
    target: &[&QuantKite],
    baseline: Option<&[&QuantKite]>,
    wind_particles: &[[i32; 3]],
    sensor_forces: &[([i32; 3], [i32; 3])],
) -> Vec<u8> {
    encode_kites(
        PAYLOAD_VERSION_2,
        target,
        baseline,
        wind_particles,
        sensor_forces,
    )
}

/// [`encode_v2`] of two whole states (tests and tools).
pub fn encode_state_v2(target: &QuantState, baseline: Option<&QuantState>) -> Vec<u8> {
    let kites: Vec<&QuantKite> = target.kites.iter().collect();
    let base: Option<Vec<&QuantKite>> = baseline.map(|b| b.kites.iter().collect());
    encode_v2(
        &kites,
        base.as_deref(),
        &target.wind_particles,
        &target.sensor_forces,
    )
}

fn encode_kites(
    version: u8,
    target: &[&QuantKite],
    baseline: Option<&[&QuantKite]>,
    wind_particles: &[[i32; 3]],
    sensor_forces: &[([i32; 3], [i32; 3])],
) -> Vec<u8> {
    let v2 = version == PAYLOAD_VERSION_2;
    let mut out = Vec::with_capacity(64 + if v2 { 16 } else { 48 } * target.len());
    out.push(version);
    out.push(if baseline.is_some() { FLAG_DELTA } else { 0 });
    // Kite count goes first; written as a fixed-size hole then moved into place (below).
    let mut body = Vec::with_capacity(out.capacity());
    let mut count = 0u64;
    let mut prev_id = 0u32;
    let mut put_id = |body: &mut Vec<u8>, id: u32| {
        put_uvarint(body, if v2 { (id - prev_id) as u64 } else { id as u64 });
        prev_id = id;
    };
    // Merge walk: in version 2 the baseline's kites missing from the target are removed.
    let mut gone = baseline
        .filter(|_| v2)
        .map(|b| b.iter().map(|k| k.id).peekable());
    // Both lists ascend by id: the baseline's kite of each target kite is found by walking.
    let mut base_at = 0usize;
    for k in target {
        let base_kite = baseline.and_then(|b| {
            while base_at < b.len() && b[base_at].id < k.id {
                base_at += 1;
            }
            b.get(base_at).copied().filter(|bk| bk.id == k.id)
        });
        if let Some(g) = gone.as_mut() {
            while let Some(id) = g.next_if(|&id| id < k.id) {
                put_id(&mut body, id);
                body.push(KIND_REMOVED);
                count += 1;
            }
            g.next_if(|&id| id == k.id);
        }
        match base_kite {
            Some(b) if v2 && (std::ptr::eq(b, *k) || b == *k) => {}
            Some(b) if b.tails == k.tails && b.words.len() == k.words.len() => {
                put_id(&mut body, k.id);
                encode_changed(&mut body, k, b);
                count += 1;
            }
            _ => {
                put_id(&mut body, k.id);
                body.push(KIND_FULL);
                put_uvarint(&mut body, k.tails as u64);
                put_uvarint(&mut body, k.words.len() as u64);
                for &w in &k.words {
                    put_ivarint(&mut body, w as i64);
                }
                count += 1;
            }
        }
    }
    if let Some(g) = gone.as_mut() {
        for id in g {
            put_id(&mut body, id);
            body.push(KIND_REMOVED);
            count += 1;
        }
    }
    put_uvarint(&mut out, count);
    out.extend_from_slice(&body);
    put_uvarint(&mut out, wind_particles.len() as u64);
    let mut prev = [0i64; 3];
    for p in wind_particles {
        put_chain(&mut out, p, &mut prev);
    }
    put_uvarint(&mut out, sensor_forces.len() as u64);
    let mut prev = [0i64; 3];
    for (p, d) in sensor_forces {
        put_chain(&mut out, p, &mut prev);
        for &c in d {
            put_ivarint(&mut out, c as i64);
        }
    }
    out
}

fn encode_changed(out: &mut Vec<u8>, k: &QuantKite, b: &QuantKite) {
    if k.words == b.words {
        out.push(KIND_UNCHANGED);
        return;
    }
    out.push(KIND_CHANGED);
    let mask_at = out.len();
    out.resize(mask_at + k.words.len().div_ceil(8), 0);
    for (i, (&t, &s)) in k.words.iter().zip(&b.words).enumerate() {
        if t != s {
            out[mask_at + i / 8] |= 1 << (i % 8);
            put_ivarint(out, t as i64 - s as i64);
        }
    }
}

fn put_chain(out: &mut Vec<u8>, p: &[i32; 3], prev: &mut [i64; 3]) {
    for i in 0..3 {
        put_ivarint(out, p[i] as i64 - prev[i]);
        prev[i] = p[i] as i64;
    }
}

/// Decodes a payload. `baseline` must be the state the payload was coded against when it is a
/// delta (the snapshot's `baseline` tick); it is ignored for a keyframe.
pub fn decode(payload: &[u8], baseline: Option<&QuantState>) -> Result<QuantState, DeltaError> {
    let mut r = Reader::new(payload);
    let version = r.u8()?;
    if version != PAYLOAD_VERSION && version != PAYLOAD_VERSION_2 {
        return Err(DeltaError::Version(version));
    }
    let v2 = version == PAYLOAD_VERSION_2;
    let flags = r.u8()?;
    if flags & !FLAG_DELTA != 0 {
        return Err(DeltaError::Flags(flags));
    }
    let baseline = if flags & FLAG_DELTA != 0 {
        Some(baseline.ok_or(DeltaError::MissingBaseline)?)
    } else {
        None
    };
    // A kite record takes at least 2 bytes (id and kind).
    let n_kites = r.count(2)?;
    let mut kites: Vec<QuantKite> = Vec::with_capacity(n_kites);
    // Version 2: the baseline's kites not listed are kept; `next_kept` walks them in id order.
    let kept: &[QuantKite] = match baseline {
        Some(b) if v2 => &b.kites,
        _ => &[],
    };
    let mut next_kept = 0usize;
    let mut prev_id: Option<u32> = None;
    for _ in 0..n_kites {
        let at = r.position();
        let raw = r.uvarint()?;
        let id = match prev_id {
            // Version 2 lists ids as gaps; a gap of 0 would repeat a kite (refused below).
            Some(p) if v2 => (p as u64).saturating_add(raw),
            _ => raw,
        };
        let id = u32::try_from(id).map_err(|_| DeltaError::OutOfRange(at))?;
        if prev_id.is_some_and(|p| p >= id) {
            return Err(DeltaError::KiteOrder(id));
        }
        prev_id = Some(id);
        while next_kept < kept.len() && kept[next_kept].id < id {
            kites.push(kept[next_kept].clone());
            next_kept += 1;
        }
        if next_kept < kept.len() && kept[next_kept].id == id {
            next_kept += 1;
        }
        let kind = r.u8()?;
        if v2 && kind == KIND_REMOVED {
            if baseline.and_then(|b| b.kite(id)).is_none() {
                return Err(DeltaError::NotInBaseline(id));
            }
            continue;
        }
        let kite = match kind {
            KIND_FULL => {
                let at = r.position();
                let tails = u32::try_from(r.uvarint()?).map_err(|_| DeltaError::OutOfRange(at))?;
                let n = r.count(1)?;
                if n as u64 > MAX_KITE_WORDS {
                    return Err(DeltaError::BadCount {
                        at,
                        count: n as u64,
                    });
                }
                let mut words = Vec::with_capacity(n);
                for _ in 0..n {
                    words.push(read_word(&mut r, 0)?);
                }
                QuantKite { id, tails, words }
            }
            KIND_CHANGED | KIND_UNCHANGED => {
                let base = baseline
                    .and_then(|b| b.kite(id))
                    .ok_or(DeltaError::NotInBaseline(id))?;
                let mut kite = base.clone();
                if kind == KIND_CHANGED {
                    let mask = r.bytes(base.words.len().div_ceil(8))?;
                    for (i, w) in kite.words.iter_mut().enumerate() {
                        if mask[i / 8] & (1 << (i % 8)) != 0 {
                            *w = read_word(&mut r, *w as i64)?;
                        }
                    }
                }
                kite
            }
            kind => return Err(DeltaError::Kind { id, kind }),
        };
        kites.push(kite);
    }
    kites.extend(kept[next_kept..].iter().cloned());
    let n = r.count(3)?;
    let mut wind_particles = Vec::with_capacity(n);
    let mut prev = [0i64; 3];
    for _ in 0..n {
        wind_particles.push(read_chain(&mut r, &mut prev)?);
    }
    let n = r.count(6)?;
    let mut sensor_forces = Vec::with_capacity(n);
    let mut prev = [0i64; 3];
    for _ in 0..n {
        let p = read_chain(&mut r, &mut prev)?;
        let d = [
            read_word(&mut r, 0)?,
            read_word(&mut r, 0)?,
            read_word(&mut r, 0)?,
        ];
        sensor_forces.push((p, d));
    }
    if r.remaining() != 0 {
        return Err(DeltaError::Trailing(r.remaining()));
    }
    Ok(QuantState {
        kites,
        wind_particles,
        // carried beside the payload (`msg::Snapshot::wind_speeds`), not in it
        wind_speeds: Vec::new(),
        sensor_forces,
    })
}

/// `base + zigzag value`, which must fit an i32.
fn read_word(r: &mut Reader, base: i64) -> Result<i32, DeltaError> {
    let at = r.position();
    let v = base
        .checked_add(r.ivarint()?)
        .ok_or(DeltaError::OutOfRange(at))?;
    i32::try_from(v).map_err(|_| DeltaError::OutOfRange(at))
}

fn read_chain(r: &mut Reader, prev: &mut [i64; 3]) -> Result<[i32; 3], DeltaError> {
    let mut p = [0i32; 3];
    for i in 0..3 {
        p[i] = read_word(r, prev[i])?;
        prev[i] = p[i] as i64;
    }
    Ok(p)
}

#[cfg(test)]
mod v2_tests {
    use super::*;

    fn kite(id: u32, x: i32, n: usize) -> QuantKite {
        QuantKite {
            id,
            tails: 2,
            words: (0..n as i32).map(|i| i + x).collect(),
        }
    }

    fn state(kites: Vec<QuantKite>) -> QuantState {
        QuantState {
            kites,
            ..QuantState::default()
        }
    }

    #[test]
    fn v2_keeps_kites_not_listed_removes_with_kind_3_and_lists_only_changes() {
        let base = state(vec![kite(3, 0, 15), kite(70, 0, 69), kite(900, 0, 15)]);
        // 3 unchanged (not listed), 70 moved, 900 gone, 1000 new.
        let target = state(vec![kite(3, 0, 15), kite(70, 5, 69), kite(1000, 1, 15)]);
        let bytes = encode_state_v2(&target, Some(&base));
        assert_eq!(bytes[0], PAYLOAD_VERSION_2);
        assert_eq!(
            bytes[2], 3,
            "three records: 70 changed, 900 removed, 1000 full"
        );
        assert_eq!(decode(&bytes, Some(&base)).unwrap(), target);
        // Kept: a payload listing nothing leaves the baseline as it was.
        let same = encode_state_v2(&base, Some(&base));
        assert_eq!(same, [2, 1, 0, 0, 0]);
        assert_eq!(decode(&same, Some(&base)).unwrap(), base);
        // A keyframe lists every kite full, whatever the baseline was.
        assert_eq!(
            decode(&encode_state_v2(&target, None), None).unwrap(),
            target
        );
    }

    #[test]
    fn v2_refuses_a_repeated_id_and_removing_what_the_baseline_lacks() {
        let base = state(vec![kite(3, 0, 15)]);
        // id 3 removed, then a gap of 0 (id 3 again).
        let repeated = [2, 1, 2, 3, KIND_REMOVED, 0, KIND_UNCHANGED, 0, 0];
        assert!(matches!(
            decode(&repeated, Some(&base)),
            Err(DeltaError::KiteOrder(3))
        ));
        let missing = [2, 1, 1, 4, KIND_REMOVED, 0, 0];
        assert_eq!(
            decode(&missing, Some(&base)),
            Err(DeltaError::NotInBaseline(4))
        );
    }
}
