//! Length checks the `mcap` crate (0.26) leaves out, made before its code
//! reads the bytes. Fuzzing the episode reader found both (see
//! fuzz/README.md):
//!
//! - a string, byte array or map inside a record whose `u32` length says
//!   more than the record holds: `parse_record` reserves that length first
//!   (up to 4 GiB) and only then finds the record short;
//! - a record inside an uncompressed chunk longer than the chunk's records:
//!   the linear reader subtracts it from what is left of the chunk, which
//!   overflows (a panic with debug assertions, a wrapped count without).

use mcap::records::op;

/// `Ok` when every length-prefixed field of a schema, channel, message or
/// metadata record lies inside `body`; other records are not parsed by the
/// reader and pass.
pub fn record_fields(opcode: u8, body: &[u8]) -> Result<(), String> {
    use Field::*;
    let layout: &[Field] = match opcode {
        op::SCHEMA => &[Fixed(2), Str, Str, Str],
        op::CHANNEL => &[Fixed(4), Str, Str, Map],
        op::MESSAGE => &[Fixed(22)],
        op::METADATA => &[Str, Map],
        _ => return Ok(()),
    };
    let mut rest = body;
    for field in layout {
        rest = field.skip(rest).ok_or_else(|| format!("record 0x{opcode:02x}: a field's length runs past the record's {} bytes", body.len()))?;
    }
    Ok(())
}

/// `Ok` when every record of every uncompressed chunk in `file` fits in
/// its chunk. Compressed chunks are decompressed into a buffer of their
/// declared size and checked by the reader itself.
pub fn chunks(file: &[u8]) -> Result<(), String> {
    const MAGIC: usize = 8;
    let mut at = MAGIC;
    while let Some((opcode, len)) = tag(file, at) {
        // A record cut short by the end of the file is still checked as
        // far as it goes: the reader starts on a chunk before it is whole.
        let body = file.get(at + 9..).unwrap_or_default();
        let body = &body[..body.len().min(len)];
        if opcode == op::CHUNK {
            chunk(body).map_err(|e| format!("the chunk at byte {at}: {e}"))?;
        }
        if body.len() < len {
            break;
        }
        at += 9 + len;
    }
    Ok(())
}

/// A record's opcode and declared length at `at`.
fn tag(b: &[u8], at: usize) -> Option<(u8, usize)> {
    let opcode = *b.get(at)?;
    let len = u64::from_le_bytes(b.get(at + 1..at + 9)?.try_into().ok()?);
    Some((opcode, usize::try_from(len).unwrap_or(usize::MAX)))
}

fn chunk(body: &[u8]) -> Result<(), String> {
    // Start and end time, uncompressed size and CRC, then the compression.
    let Some((compression, rest)) = body.get(28..).and_then(string) else { return Ok(()) };
    if !compression.is_empty() {
        return Ok(());
    }
    let Some(records_len) = rest.get(..8).map(|b| u64::from_le_bytes(b.try_into().unwrap_or_default())) else {
        return Ok(());
    };
    // Each record must fit in what the chunk declares for its records,
    // whether or not the file holds them all (if not, the reader stops at
    // the end of the file).
    let records = &rest[8..];
    let mut at = 0u64;
    while at < records_len {
        // Fewer bytes left than a record's opcode and length: the reader
        // would take its 9 from past the chunk and subtract them from the
        // 1-8 it has left (the run-file fuzzer's overflow).
        if records_len - at < 9 {
            return Err(format!("the records end {} bytes into a record's 9-byte header at byte {at}", records_len - at));
        }
        let Some((_, len)) = usize::try_from(at).ok().and_then(|i| tag(records, i)) else { break };
        let end = at.checked_add(9).and_then(|e| e.checked_add(len as u64));
        if end.is_none_or(|e| e > records_len) {
            return Err(format!("the record at byte {at} of its records runs past their {records_len} bytes"));
        }
        at = end.unwrap_or(records_len);
    }
    Ok(())
}

/// A `u32`-length-prefixed string or byte array, and what follows it.
fn string(b: &[u8]) -> Option<(&[u8], &[u8])> {
    let len = u32::from_le_bytes(b.get(..4)?.try_into().ok()?) as usize;
    Some((b.get(4..4 + len)?, &b[4 + len..]))
}

enum Field {
    Fixed(usize),
    Str,
    /// A `u32` byte length, then string pairs filling it exactly.
    Map,
}

impl Field {
    fn skip<'b>(&self, b: &'b [u8]) -> Option<&'b [u8]> {
        match self {
            Field::Fixed(n) => b.get(*n..),
            Field::Str => string(b).map(|(_, rest)| rest),
            Field::Map => {
                let (mut pairs, rest) = string(b)?;
                while !pairs.is_empty() {
                    pairs = string(string(pairs)?.1)?.1;
                }
                Some(rest)
            }
        }
    }
}
