//! A walk over a MAT-file's element tags before `matrw` parses it.
//!
//! `matrw` trusts the sizes a file declares: a tag (in a compressed element,
//! where the outer size cannot vouch for it) that promises gigabytes makes
//! it reserve them before reading a byte, and nested cells recurse without
//! bound. Fuzzing found both (fuzz/artifacts/mat). This walk refuses, with
//! the byte offset, any element that claims more bytes than its container
//! holds, any array whose dimensions promise more elements than its bytes
//! can hold, nesting deeper than any real file, and compressed elements
//! that inflate past [`MAX_INFLATED`].

use std::io::Read;

/// The header of a level-5 MAT-file (text, subsystem offset, version, endian).
const HEADER_BYTES: usize = 128;
const MI_MATRIX: u32 = 14;
const MI_COMPRESSED: u32 = 15;
/// Classes whose elements each take at least one byte of the array's data
/// (cells: one tagged element each); structs, objects and sparse arrays
/// can have dimensions without data.
const DENSE_CLASSES: [u32; 12] = [1, 4, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15];
/// Nesting of matrices within matrices. The Brain4Cars files nest four deep.
const MAX_DEPTH: usize = 32;
/// Inflated size of one compressed element. The largest real file inflates
/// to a few megabytes; this bound only stops a deflate bomb.
pub const MAX_INFLATED: u64 = 256 << 20;

/// Checks every element of the file; `Ok` means matrw's reads are bounded
/// by the bytes present.
pub fn check(bytes: &[u8]) -> Result<(), String> {
    let Some(endian) = bytes.get(126..HEADER_BYTES) else {
        return Err(format!("{} bytes, shorter than the {HEADER_BYTES}-byte MAT header", bytes.len()));
    };
    let big = match endian {
        b"IM" => false,
        b"MI" => true,
        _ => return Err("the header's endian indicator is neither `IM` nor `MI`".into()),
    };
    Walk { big }.elements(&bytes[HEADER_BYTES..], HEADER_BYTES, 0)
}

struct Walk {
    big: bool,
}

impl Walk {
    fn u32_at(&self, b: &[u8], at: usize) -> Option<u32> {
        let raw: [u8; 4] = b.get(at..at + 4)?.try_into().ok()?;
        Some(if self.big { u32::from_be_bytes(raw) } else { u32::from_le_bytes(raw) })
    }

    /// The tagged elements in `b` (which starts at file offset `base`):
    /// their type, data and the offset of their data. Compressed and nested
    /// matrices are walked as they are met.
    fn elements(&self, b: &[u8], base: usize, depth: usize) -> Result<(), String> {
        for (ty, data, at) in self.tags(b, base)? {
            self.element(ty, data, at, depth)?;
        }
        Ok(())
    }

    fn tags<'b>(&self, b: &'b [u8], base: usize) -> Result<Vec<(u32, &'b [u8], usize)>, String> {
        let mut out = Vec::new();
        let mut pos = 0;
        // Fewer than 8 bytes left is padding (or nothing) for matrw too.
        while let (Some(first), Some(second)) = (self.u32_at(b, pos), self.u32_at(b, pos + 4)) {
            if first >> 16 != 0 {
                // Small element: type and size in one word, data in the next.
                out.push((first & 0xffff, &b[pos + 4..pos + 4 + (first >> 16).min(4) as usize], base + pos));
                pos += 8;
                continue;
            }
            let size = second as usize;
            let rest = b.len() - pos - 8;
            if size > rest {
                return Err(format!("the element at byte {} declares {size} bytes but {rest} follow", base + pos));
            }
            out.push((first, &b[pos + 8..pos + 8 + size], base + pos + 8));
            // Data is padded to 8 bytes, except a compressed element's.
            let padded = if first == MI_COMPRESSED { size } else { size.div_ceil(8) * 8 };
            pos += 8 + padded;
        }
        Ok(out)
    }

    fn element(&self, ty: u32, data: &[u8], at: usize, depth: usize) -> Result<(), String> {
        if depth > MAX_DEPTH {
            return Err(format!("the element at byte {at} is nested more than {MAX_DEPTH} matrices deep"));
        }
        match ty {
            MI_MATRIX => self.matrix(data, at, depth),
            MI_COMPRESSED => {
                let mut inflated = Vec::new();
                flate2::read::ZlibDecoder::new(data)
                    .take(MAX_INFLATED + 1)
                    .read_to_end(&mut inflated)
                    .map_err(|e| format!("the compressed element at byte {at} does not inflate: {e}"))?;
                if inflated.len() as u64 > MAX_INFLATED {
                    return Err(format!("the compressed element at byte {at} inflates past {MAX_INFLATED} bytes"));
                }
                // Offsets inside inflated data are not file offsets: count
                // them from the inflated start, after the element's own.
                self.elements(&inflated, 0, depth + 1)
                    .map_err(|e| format!("inside the compressed element at byte {at} (inflated offsets): {e}"))
            }
            _ => Ok(()),
        }
    }

    /// A matrix: array flags, dimensions, name, then data or nested matrices.
    fn matrix(&self, data: &[u8], at: usize, depth: usize) -> Result<(), String> {
        let tags = self.tags(data, at)?;
        if let [(_, flags, _), (_, dims, dims_at), ..] = tags.as_slice() {
            let class = self.u32_at(flags, 0).unwrap_or(0) & 0xff;
            let count = dims
                .chunks_exact(4)
                .map(|c| self.u32_at(c, 0).map_or(0, |d| d as i32).max(0) as u64)
                .try_fold(1u64, u64::checked_mul);
            if DENSE_CLASSES.contains(&class) && count.is_none_or(|n| n > data.len() as u64) {
                return Err(format!("the dimensions at byte {dims_at} promise more elements than the matrix's {} bytes hold", data.len()));
            }
        }
        for (ty, sub, sub_at) in tags {
            self.element(ty, sub, sub_at, depth + 1)?;
        }
        Ok(())
    }
}
