//! A checked view over `matrw` values: every accessor says what it expected
//! instead of returning a silent default, so importers can name the field
//! that was wrong.

use std::cell::Cell;
use std::panic::{catch_unwind, AssertUnwindSafe};

use matrw::{MatFile, MatVariable, MatlabType};

/// Parses a MAT-file held in memory.
///
/// `matrw`'s parser unwraps internally on some malformed input (a truncated
/// deflate stream, for one), so a corrupt file could panic inside it; the
/// panic is caught here and turned into an error, because bad input must
/// never take the process down. The library installs no panic hook: a
/// program that wants the caught panic's message off stderr installs one
/// that stays silent while [`catching_parser_panic`] is true (the CLI does).
pub fn parse(bytes: &[u8]) -> Result<MatFile, String> {
    // A panic is caught below, but a huge declared size makes matrw
    // allocate first, which no catch can undo: check the sizes before.
    super::mat_guard::check(bytes).map_err(|why| format!("not a readable MAT-file: {why}"))?;
    CATCHING.with(|c| c.set(true));
    let result = catch_unwind(AssertUnwindSafe(|| matrw::load_matfile_from_u8(bytes)));
    CATCHING.with(|c| c.set(false));
    match result {
        Ok(Ok(file)) => Ok(file),
        Ok(Err(e)) => Err(format!("not a readable MAT-file (v5/v7): {}", first_cause(&format!("{e:?}")))),
        Err(payload) => {
            let why = payload
                .downcast_ref::<String>()
                .map(String::as_str)
                .or_else(|| payload.downcast_ref::<&str>().copied())
                .unwrap_or("malformed structure");
            Err(format!("not a readable MAT-file: {}", first_cause(why)))
        }
    }
}

thread_local! {
    static CATCHING: Cell<bool> = const { Cell::new(false) };
}

/// Whether this thread is inside [`parse`]'s catch: a panic now is bad
/// input that [`parse`] turns into an error, not a bug to report.
pub fn catching_parser_panic() -> bool {
    CATCHING.with(Cell::get)
}

/// binrw's errors print a framed, coloured backtrace; keep the one line
/// that says what went wrong.
fn first_cause(text: &str) -> String {
    let mut plain = String::with_capacity(text.len());
    let mut chars = text.chars();
    while let Some(c) = chars.next() {
        if c == '\u{1b}' {
            // Skip an ANSI colour sequence: ESC [ ... m
            for d in chars.by_ref() {
                if d == 'm' {
                    break;
                }
            }
        } else {
            plain.push(c);
        }
    }
    let line = plain
        .lines()
        .map(str::trim)
        .find(|l| l.contains("Error:"))
        .map(|l| l.trim_start_matches(|c: char| c.is_ascii_digit() || c == ':' || c == ' '))
        .or_else(|| plain.lines().map(str::trim).find(|l| !l.is_empty()))
        .unwrap_or("unknown error");
    line.chars().take(200).collect()
}

pub fn variable<'a>(file: &'a MatFile, name: &str) -> Result<&'a MatVariable, String> {
    file.iter()
        .find(|(k, _)| k.as_str() == name)
        .map(|(_, v)| v)
        .ok_or_else(|| format!("variable `{name}` is missing"))
}

pub fn field<'a>(v: &'a MatVariable, name: &str) -> Result<&'a MatVariable, String> {
    match v {
        MatVariable::Structure(s) => s.get(name).ok_or_else(|| format!("field `{name}` is missing")),
        _ => Err(format!("expected a struct holding `{name}`, found {}", kind(v))),
    }
}

pub fn kind(v: &MatVariable) -> &'static str {
    match v {
        MatVariable::NumericArray(_) => "a numeric array",
        MatVariable::SparseArray(_) => "a sparse array",
        MatVariable::StructureArray(_) => "a struct array",
        MatVariable::CellArray(_) => "a cell array",
        MatVariable::Structure(_) => "a struct",
        MatVariable::Compressed(_) => "a compressed element",
        _ => "an unsupported element",
    }
}

/// A real numeric array of any numeric class, as f64 in column-major order,
/// with its dimensions.
pub fn numeric(v: &MatVariable, what: &str) -> Result<(Vec<usize>, Vec<f64>), String> {
    let MatVariable::NumericArray(a) = v else {
        return Err(format!("`{what}`: expected a numeric array, found {}", kind(v)));
    };
    if a.value_cmp.is_some() {
        return Err(format!("`{what}`: expected real numbers, found complex"));
    }
    let values: Vec<f64> = match &a.value {
        MatlabType::F64(x) => x.clone(),
        MatlabType::F32(x) => widen(x),
        MatlabType::I8(x) => widen(x),
        MatlabType::U8(x) => widen(x),
        MatlabType::I16(x) => widen(x),
        MatlabType::U16(x) => widen(x),
        MatlabType::I32(x) => widen(x),
        MatlabType::U32(x) => widen(x),
        // 64-bit integers beyond 2^53 lose precision; none of the fields
        // read here can hold such values.
        MatlabType::I64(x) => x.iter().map(|&y| y as f64).collect(),
        MatlabType::U64(x) => x.iter().map(|&y| y as f64).collect(),
        MatlabType::BOOL(x) => x.iter().map(|&y| f64::from(u8::from(y))).collect(),
        MatlabType::UTF8(_) | MatlabType::UTF16(_) => {
            return Err(format!("`{what}`: expected numbers, found characters"))
        }
    };
    let expected: usize = a.dim.iter().product();
    if values.len() != expected {
        return Err(format!(
            "`{what}`: dimensions {:?} promise {expected} values but {} are stored",
            a.dim,
            values.len()
        ));
    }
    Ok((a.dim.clone(), values))
}

fn widen<T: Copy + Into<f64>>(x: &[T]) -> Vec<f64> {
    x.iter().map(|&y| y.into()).collect()
}

pub fn scalar(v: &MatVariable, what: &str) -> Result<f64, String> {
    let (dim, values) = numeric(v, what)?;
    match values.as_slice() {
        [x] => Ok(*x),
        _ => Err(format!("`{what}`: expected a scalar, found dimensions {dim:?}")),
    }
}

/// A character array as a string; an empty numeric array (MATLAB's `''` is
/// often saved as a 0x0 double) reads as the empty string.
pub fn string(v: &MatVariable, what: &str) -> Result<String, String> {
    if let MatVariable::NumericArray(a) = v {
        if let MatlabType::UTF8(chars) | MatlabType::UTF16(chars) = &a.value {
            return Ok(chars.iter().collect());
        }
    }
    match numeric(v, what) {
        Ok((_, values)) if values.is_empty() => Ok(String::new()),
        _ => Err(format!("`{what}`: expected a character array, found {}", kind(v))),
    }
}

/// The elements of a cell array (or of a struct array) in column-major order.
pub fn elements<'a>(v: &'a MatVariable, what: &str) -> Result<Vec<&'a MatVariable>, String> {
    let count: usize = match v {
        MatVariable::CellArray(a) => a.dim.iter().product(),
        MatVariable::StructureArray(a) => a.dim.iter().product(),
        MatVariable::Structure(_) => return Ok(vec![v]),
        _ => return Err(format!("`{what}`: expected a cell or struct array, found {}", kind(v))),
    };
    let mut out = Vec::with_capacity(count);
    for i in 0..count {
        match &v[i] {
            MatVariable::Unsupported | MatVariable::Null => {
                return Err(format!("`{what}`: element {} of {count} is unreadable", i + 1))
            }
            e => out.push(e),
        }
    }
    Ok(out)
}

/// A 2xN matrix of points (column-major: x0, y0, x1, y1, ...). Any empty
/// array, whatever its dimensions, is zero points: that is how the tracker
/// writes a lost match.
pub fn points(v: &MatVariable, what: &str) -> Result<Vec<[f64; 2]>, String> {
    let (dim, values) = numeric(v, what)?;
    if values.is_empty() {
        return Ok(Vec::new());
    }
    if dim.first() != Some(&2) || dim.len() != 2 {
        return Err(format!("`{what}`: expected a 2xN point matrix, found dimensions {dim:?}"));
    }
    Ok(values.chunks_exact(2).map(|c| [c[0], c[1]]).collect())
}

/// A numeric array of exactly `N` values, whatever its orientation.
pub fn fixed<const N: usize>(v: &MatVariable, what: &str) -> Result<[f64; N], String> {
    let (dim, values) = numeric(v, what)?;
    values
        .try_into()
        .map_err(|_| format!("`{what}`: expected {N} values, found dimensions {dim:?}"))
}
