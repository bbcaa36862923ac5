//! The published Brain4Cars folds: `fold_<k>/{train,test}_data_<id>.pik`,
//! Python 2 pickles of dicts of numpy arrays, read through [`pickle`].
//!
//! Train files hold one `features` float32 array `[T, N, D]` and one `labels`
//! int64 array `[T, N]`; test files hold lists of `[T, 1, D]` and `[T, 1]`
//! arrays, one per event. Both carry `actions`, the class names: label `l`
//! in `1..=K` means `actions[l - 1]`, and 0 marks a padding step.

use std::path::{Path, PathBuf};

use super::pickle::{self, PickleError, Value};
use crate::train::data::LabelledSequence;

/// Element type and values of an array, in C (row-major) order.
#[derive(Debug, Clone, PartialEq)]
pub enum ArrayData {
    F32(Vec<f32>),
    F64(Vec<f64>),
    I32(Vec<i32>),
    I64(Vec<i64>),
    U8(Vec<u8>),
    Bool(Vec<bool>),
}

impl ArrayData {
    /// numpy's name of the element type.
    pub fn dtype_name(&self) -> &'static str {
        match self {
            ArrayData::F32(_) => "float32",
            ArrayData::F64(_) => "float64",
            ArrayData::I32(_) => "int32",
            ArrayData::I64(_) => "int64",
            ArrayData::U8(_) => "uint8",
            ArrayData::Bool(_) => "bool",
        }
    }

    pub fn len(&self) -> usize {
        match self {
            ArrayData::F32(v) => v.len(),
            ArrayData::F64(v) => v.len(),
            ArrayData::I32(v) => v.len(),
            ArrayData::I64(v) => v.len(),
            ArrayData::U8(v) => v.len(),
            ArrayData::Bool(v) => v.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// A numpy array out of a pickle. The element count always equals the
/// product of the shape, so the fields are private.
#[derive(Debug, Clone, PartialEq)]
pub struct NdArray {
    shape: Vec<usize>,
    data: ArrayData,
}

/// Why a pickled value is not an array this reader takes.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ArrayError {
    #[error("expected a numpy array (BUILD of numpy.core.multiarray._reconstruct), got {found}")]
    NotAnArray { found: String },
    #[error("array state: expected {expected}")]
    BadState { expected: &'static str },
    #[error("expected a numpy.dtype, got {found}")]
    NotADtype { found: String },
    #[error("unsupported dtype {0:?} (supported: f4 f8 i4 i8 u1 b1)")]
    UnsupportedDtype(String),
    #[error("unsupported dtype byte order {0:?} for {1}")]
    UnsupportedByteOrder(String, &'static str),
    #[error("structured or sub-array dtypes are not supported")]
    StructuredDtype,
    #[error("unsupported dtype state version {0}")]
    DtypeVersion(i64),
    #[error("shape {shape:?} has more elements than memory can hold")]
    ShapeOverflow { shape: Vec<usize> },
    #[error("shape {shape:?} of {dtype} needs {expected} bytes, the data has {got}")]
    SizeMismatch { shape: Vec<usize>, dtype: &'static str, expected: usize, got: usize },
}

impl NdArray {
    /// Interprets numpy's pickled form: `_reconstruct(ndarray, (0,), 'b')`
    /// then BUILD with `([1,] shape, dtype, is_fortran, raw bytes)`.
    pub fn from_value(value: &Value) -> Result<NdArray, ArrayError> {
        let not_array = || ArrayError::NotAnArray { found: describe(value) };
        let Value::Build { object, state } = value else { return Err(not_array()) };
        if !is_ndarray_reconstruct(object) {
            return Err(not_array());
        }
        let state = state.items().ok_or(ArrayError::BadState { expected: "a tuple" })?;
        // numpy writes a leading version 1; very old pickles omit it.
        let (shape, dtype, fortran, raw) = match state {
            [version, shape, dtype, fortran, raw] if version.as_int() == Some(1) => (shape, dtype, fortran, raw),
            [shape, dtype, fortran, raw] => (shape, dtype, fortran, raw),
            _ => return Err(ArrayError::BadState { expected: "(1, shape, dtype, is_fortran, data)" }),
        };
        let shape = parse_shape(shape)?;
        let dtype = Dtype::from_value(dtype)?;
        let fortran = match fortran.as_int() {
            Some(0) => false,
            Some(1) => true,
            _ => return Err(ArrayError::BadState { expected: "a bool is_fortran" }),
        };
        let raw = raw_bytes(raw)?;
        let count = element_count(&shape)?;
        let expected =
            count.checked_mul(dtype.kind.size()).ok_or_else(|| ArrayError::ShapeOverflow { shape: shape.clone() })?;
        if raw.len() != expected {
            return Err(ArrayError::SizeMismatch { shape, dtype: dtype.kind.name(), expected, got: raw.len() });
        }
        let mut data = dtype.decode(&raw);
        if fortran {
            data = reorder_fortran(data, &shape);
        }
        Ok(NdArray { shape, data })
    }

    pub fn shape(&self) -> &[usize] {
        &self.shape
    }

    pub fn data(&self) -> &ArrayData {
        &self.data
    }

    pub fn into_data(self) -> ArrayData {
        self.data
    }

    pub fn dtype_name(&self) -> &'static str {
        self.data.dtype_name()
    }
}

/// A value's type for messages, naming globals and reduce targets so a
/// wrong object says what it is.
fn describe(value: &Value) -> String {
    match value {
        Value::Global { module, name } => format!("global {module}.{name}"),
        Value::Reduce { callable, .. } => format!("a call of {}", describe(callable)),
        Value::Build { object, .. } => format!("a built {}", describe(object)),
        other => other.type_name().to_owned(),
    }
}

fn is_ndarray_reconstruct(object: &Value) -> bool {
    let Value::Reduce { callable, args } = object else { return false };
    // numpy 2 renamed numpy.core to numpy._core; either may appear.
    let known = callable.is_global("numpy.core.multiarray", "_reconstruct")
        || callable.is_global("numpy._core.multiarray", "_reconstruct");
    let class_ok = args.items().and_then(|a| a.first()).is_some_and(|c| c.is_global("numpy", "ndarray"));
    known && class_ok
}

fn parse_shape(shape: &Value) -> Result<Vec<usize>, ArrayError> {
    let bad = ArrayError::BadState { expected: "a shape tuple of non-negative ints" };
    let dims = shape.items().ok_or_else(|| bad.clone())?;
    dims.iter().map(|d| d.as_int().and_then(|d| usize::try_from(d).ok()).ok_or_else(|| bad.clone())).collect()
}

fn element_count(shape: &[usize]) -> Result<usize, ArrayError> {
    shape
        .iter()
        .try_fold(1usize, |n, &d| n.checked_mul(d))
        .ok_or_else(|| ArrayError::ShapeOverflow { shape: shape.to_vec() })
}

/// The array's raw bytes: a Python 2 `str`, a Latin-1 `unicode` (what a
/// Python 2 `str` becomes under Python 3's `encoding='latin1'`), or Python
/// 3's protocol-2 spelling of bytes, `_codecs.encode(text, 'latin1')`.
fn raw_bytes(raw: &Value) -> Result<Vec<u8>, ArrayError> {
    let bad = || ArrayError::BadState { expected: "raw data bytes" };
    match raw {
        Value::Bytes(b) => Ok(b.clone()),
        Value::Str(s) => latin1(s).ok_or_else(bad),
        Value::Reduce { callable, args } if callable.is_global("_codecs", "encode") => match args.items() {
            Some([Value::Str(s), enc]) if enc.as_text().is_some_and(|e| e == "latin1" || e == "latin-1") => {
                latin1(s).ok_or_else(bad)
            }
            _ => Err(bad()),
        },
        _ => Err(bad()),
    }
}

fn latin1(s: &str) -> Option<Vec<u8>> {
    s.chars().map(|c| u8::try_from(u32::from(c)).ok()).collect()
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    F4,
    F8,
    I4,
    I8,
    U1,
    B1,
}

impl Kind {
    fn parse(code: &str) -> Option<Kind> {
        Some(match code {
            "f4" => Kind::F4,
            "f8" => Kind::F8,
            "i4" => Kind::I4,
            "i8" => Kind::I8,
            "u1" => Kind::U1,
            "b1" => Kind::B1,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Kind::F4 | Kind::I4 => 4,
            Kind::F8 | Kind::I8 => 8,
            Kind::U1 | Kind::B1 => 1,
        }
    }

    fn name(self) -> &'static str {
        match self {
            Kind::F4 => "float32",
            Kind::F8 => "float64",
            Kind::I4 => "int32",
            Kind::I8 => "int64",
            Kind::U1 => "uint8",
            Kind::B1 => "bool",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Dtype {
    kind: Kind,
    big_endian: bool,
}

impl Dtype {
    /// `numpy.dtype(code, 0, 1)`, usually BUILT with the state
    /// `(3, order, subarray, names, fields, elsize, alignment, flags)`.
    fn from_value(value: &Value) -> Result<Dtype, ArrayError> {
        let not_dtype = || ArrayError::NotADtype { found: describe(value) };
        let (call, state) = match value {
            Value::Build { object, state } => (object.as_ref(), Some(state.as_ref())),
            other => (other, None),
        };
        let Value::Reduce { callable, args } = call else { return Err(not_dtype()) };
        if !callable.is_global("numpy", "dtype") {
            return Err(not_dtype());
        }
        let code = args.items().and_then(|a| a.first()).and_then(Value::as_text).ok_or_else(not_dtype)?;
        let kind = Kind::parse(&code).ok_or_else(|| ArrayError::UnsupportedDtype(code.into_owned()))?;
        // Without a state numpy keeps the native order.
        let order = match state {
            Some(state) => dtype_order(state)?,
            None => "=".to_owned(),
        };
        let big_endian = match order.as_str() {
            "<" => false,
            ">" => true,
            "=" => cfg!(target_endian = "big"),
            "|" if kind.size() == 1 => false,
            _ => return Err(ArrayError::UnsupportedByteOrder(order, kind.name())),
        };
        Ok(Dtype { kind, big_endian })
    }

    fn decode(self, raw: &[u8]) -> ArrayData {
        let big = self.big_endian;
        match self.kind {
            Kind::F4 => ArrayData::F32(decode(raw, big, f32::from_le_bytes, f32::from_be_bytes)),
            Kind::F8 => ArrayData::F64(decode(raw, big, f64::from_le_bytes, f64::from_be_bytes)),
            Kind::I4 => ArrayData::I32(decode(raw, big, i32::from_le_bytes, i32::from_be_bytes)),
            Kind::I8 => ArrayData::I64(decode(raw, big, i64::from_le_bytes, i64::from_be_bytes)),
            Kind::U1 => ArrayData::U8(raw.to_vec()),
            Kind::B1 => ArrayData::Bool(raw.iter().map(|&b| b != 0).collect()),
        }
    }
}

/// The byte-order character of a dtype state; rejects structured dtypes.
fn dtype_order(state: &Value) -> Result<String, ArrayError> {
    let bad = ArrayError::BadState { expected: "a dtype state (3, order, None, None, None, ...)" };
    let items = state.items().ok_or_else(|| bad.clone())?;
    let [version, order, subarray, names, fields, ..] = items else { return Err(bad) };
    match version.as_int() {
        Some(3 | 4) => {}
        Some(v) => return Err(ArrayError::DtypeVersion(v)),
        None => return Err(bad),
    }
    if [subarray, names, fields].iter().any(|v| **v != Value::None) {
        return Err(ArrayError::StructuredDtype);
    }
    order.as_text().map(|o| o.into_owned()).ok_or(bad)
}

/// Fixed-size elements in either byte order; `raw` has a whole number of
/// them (checked by the caller), so no remainder is dropped.
fn decode<T, const N: usize>(raw: &[u8], big: bool, le: fn([u8; N]) -> T, be: fn([u8; N]) -> T) -> Vec<T> {
    let (chunks, _) = raw.as_chunks::<N>();
    let convert = if big { be } else { le };
    chunks.iter().map(|c| convert(*c)).collect()
}

/// Fortran (column-major) to C (row-major) order, whatever the element type.
fn reorder_fortran(data: ArrayData, shape: &[usize]) -> ArrayData {
    match data {
        ArrayData::F32(v) => ArrayData::F32(fortran_to_c(&v, shape)),
        ArrayData::F64(v) => ArrayData::F64(fortran_to_c(&v, shape)),
        ArrayData::I32(v) => ArrayData::I32(fortran_to_c(&v, shape)),
        ArrayData::I64(v) => ArrayData::I64(fortran_to_c(&v, shape)),
        ArrayData::U8(v) => ArrayData::U8(fortran_to_c(&v, shape)),
        ArrayData::Bool(v) => ArrayData::Bool(fortran_to_c(&v, shape)),
    }
}

/// Walks the C indices, last fastest, tracking the matching Fortran offset.
fn fortran_to_c<T: Copy>(data: &[T], shape: &[usize]) -> Vec<T> {
    // Fortran strides: the first axis is contiguous. The product fits, as
    // the caller checked the element count.
    let mut strides = Vec::with_capacity(shape.len());
    let mut stride = 1usize;
    for &d in shape {
        strides.push(stride);
        stride = stride.saturating_mul(d);
    }
    let mut index = vec![0usize; shape.len()];
    let mut offset = 0usize;
    let mut out = Vec::with_capacity(data.len());
    for _ in 0..data.len() {
        if let Some(&v) = data.get(offset) {
            out.push(v);
        }
        for ((i, &d), &s) in index.iter_mut().zip(shape).zip(&strides).rev() {
            *i += 1;
            offset = offset.saturating_add(s);
            if *i < d {
                break;
            }
            offset = offset.saturating_sub(s.saturating_mul(d));
            *i = 0;
        }
    }
    out
}

/// The train or the test half of a fold.
#[derive(Debug, Clone, PartialEq)]
pub struct FoldSplit {
    pub sequences: Vec<LabelledSequence>,
    /// Class names; label `l` (1-based) names `actions[l - 1]`.
    pub actions: Vec<String>,
}

impl FoldSplit {
    /// D, the length of each feature vector (`None` for an empty split).
    pub fn feature_dim(&self) -> Option<usize> {
        self.sequences.first().and_then(|s| s.features.first()).map(Vec::len)
    }
}

/// Both halves of one `fold_<k>` directory.
#[derive(Debug, Clone, PartialEq)]
pub struct Fold {
    pub train: FoldSplit,
    pub test: FoldSplit,
}

/// Why a fold pickle's content is not a fold split.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SplitError {
    #[error(transparent)]
    Pickle(#[from] PickleError),
    #[error("{field}: {source}")]
    Array { field: String, source: ArrayError },
    #[error("{field}: {problem}")]
    Layout { field: String, problem: String },
}

fn layout(field: impl Into<String>, problem: impl Into<String>) -> SplitError {
    SplitError::Layout { field: field.into(), problem: problem.into() }
}

/// A fold file or directory that could not be read, naming it.
#[derive(Debug, thiserror::Error)]
pub enum FoldError {
    #[error("{}: {source}", path.display())]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{}: {source}", path.display())]
    Content { path: PathBuf, source: SplitError },
    #[error("{}: expected one {prefix}*.pik file, found {found}", dir.display())]
    SplitFile { dir: PathBuf, prefix: &'static str, found: usize },
    #[error("{}: train actions {train:?} differ from test actions {test:?}", dir.display())]
    ActionsDiffer { dir: PathBuf, train: Vec<String>, test: Vec<String> },
}

/// Reads one train or test fold pickle.
pub fn read_fold_file(path: &Path) -> Result<FoldSplit, FoldError> {
    let bytes = std::fs::read(path).map_err(|source| FoldError::Io { path: path.to_path_buf(), source })?;
    parse_fold_split(&bytes).map_err(|source| FoldError::Content { path: path.to_path_buf(), source })
}

/// Reads the `train_data_*.pik` and `test_data_*.pik` of one fold directory.
pub fn read_fold(dir: &Path) -> Result<Fold, FoldError> {
    let train = read_fold_file(&split_file(dir, "train_data_")?)?;
    let test = read_fold_file(&split_file(dir, "test_data_")?)?;
    if train.actions != test.actions {
        return Err(FoldError::ActionsDiffer { dir: dir.to_path_buf(), train: train.actions, test: test.actions });
    }
    Ok(Fold { train, test })
}

/// The `fold_<k>` directories of a setting directory (e.g. `folds/all`),
/// sorted by k.
pub fn fold_dirs(setting_dir: &Path) -> Result<Vec<PathBuf>, FoldError> {
    let io = |source| FoldError::Io { path: setting_dir.to_path_buf(), source };
    let mut folds = Vec::new();
    for entry in std::fs::read_dir(setting_dir).map_err(io)? {
        let entry = entry.map_err(io)?;
        let name = entry.file_name();
        let k = name.to_str().and_then(|n| n.strip_prefix("fold_")).and_then(|k| k.parse::<u32>().ok());
        if let Some(k) = k {
            if entry.path().is_dir() {
                folds.push((k, entry.path()));
            }
        }
    }
    folds.sort();
    Ok(folds.into_iter().map(|(_, p)| p).collect())
}

fn split_file(dir: &Path, prefix: &'static str) -> Result<PathBuf, FoldError> {
    let io = |source| FoldError::Io { path: dir.to_path_buf(), source };
    let mut found = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(io)? {
        let path = entry.map_err(io)?.path();
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or_default();
        if name.starts_with(prefix) && name.ends_with(".pik") {
            found.push(path);
        }
    }
    match <[PathBuf; 1]>::try_from(found) {
        Ok([path]) => Ok(path),
        Err(found) => Err(FoldError::SplitFile { dir: dir.to_path_buf(), prefix, found: found.len() }),
    }
}

/// Decodes a fold pickle held in memory (train or test layout).
pub fn parse_fold_split(bytes: &[u8]) -> Result<FoldSplit, SplitError> {
    split_from_value(&pickle::parse(bytes)?)
}

fn split_from_value(root: &Value) -> Result<FoldSplit, SplitError> {
    if !matches!(root, Value::Dict(_)) {
        return Err(layout("top level", format!("expected a dict, got {}", describe(root))));
    }
    let actions = read_actions(field(root, "actions")?)?;
    let features = field(root, "features")?;
    let labels = field(root, "labels")?;
    let mut out = Blocks { actions: actions.len(), dim: None, sequences: Vec::new() };
    match (features, labels) {
        // Test layout: one [T, 1, D] / [T, 1] pair per event.
        (Value::List(fs), Value::List(ls)) => {
            if fs.len() != ls.len() {
                return Err(layout("labels", format!("expected {} arrays like features, got {}", fs.len(), ls.len())));
            }
            for (i, (f, l)) in fs.iter().zip(ls).enumerate() {
                out.add(&format!("features[{i}]"), f, &format!("labels[{i}]"), l)?;
            }
        }
        // Train layout: one [T, N, D] / [T, N] pair.
        (f, l) if !matches!(f, Value::List(_)) && !matches!(l, Value::List(_)) => {
            out.add("features", f, "labels", l)?;
        }
        (f, l) => {
            let problem =
                format!("expected two arrays or two lists of arrays, got {} and {}", describe(f), describe(l));
            return Err(layout("features/labels", problem));
        }
    }
    Ok(FoldSplit { sequences: out.sequences, actions })
}

fn field<'v>(root: &'v Value, key: &str) -> Result<&'v Value, SplitError> {
    root.get(key).ok_or_else(|| {
        let keys: Vec<String> = match root {
            Value::Dict(pairs) => pairs.iter().filter_map(|(k, _)| k.as_text().map(|k| k.into_owned())).collect(),
            _ => Vec::new(),
        };
        layout(key, format!("missing; the dict has keys {keys:?}"))
    })
}

fn read_actions(value: &Value) -> Result<Vec<String>, SplitError> {
    let bad = || layout("actions", format!("expected a list of strings, got {}", describe(value)));
    let items = value.items().ok_or_else(bad)?;
    items.iter().map(|a| a.as_text().map(|t| t.into_owned()).ok_or_else(bad)).collect()
}

/// Collects sequences from feature/label array pairs, checking that they
/// agree with each other and with earlier pairs.
struct Blocks {
    actions: usize,
    dim: Option<usize>,
    sequences: Vec<LabelledSequence>,
}

impl Blocks {
    fn add(&mut self, fname: &str, features: &Value, lname: &str, labels: &Value) -> Result<(), SplitError> {
        let array = |name: &str, v: &Value| {
            NdArray::from_value(v).map_err(|source| SplitError::Array { field: name.to_owned(), source })
        };
        let (f, l) = (array(fname, features)?, array(lname, labels)?);
        let (ArrayData::F32(fdata), &[t, n, d]) = (f.data(), f.shape()) else {
            let got = format!("got {} of {}", f.dtype_name(), f.shape().len());
            return Err(layout(fname, format!("expected float32 array of 3 dims, {got}")));
        };
        let (ArrayData::I64(ldata), &[lt, ln]) = (l.data(), l.shape()) else {
            let got = format!("got {} of {}", l.dtype_name(), l.shape().len());
            return Err(layout(lname, format!("expected int64 array of 2 dims, {got}")));
        };
        // With T >= 1, N is bounded by the label data actually present.
        if t == 0 {
            return Err(layout(fname, "expected at least one time step, got shape [0, ..]"));
        }
        if (lt, ln) != (t, n) {
            return Err(layout(lname, format!("expected shape [{t}, {n}] to match features, got [{lt}, {ln}]")));
        }
        match self.dim {
            Some(dim) if dim != d => {
                return Err(layout(
                    fname,
                    format!("expected feature dimension {dim} like the earlier arrays, got {d}"),
                ));
            }
            _ => self.dim = Some(d),
        }
        for seq in 0..n {
            let sequence = self.sequence(fdata, ldata, (t, n, d), seq).map_err(|p| layout(lname, p))?;
            self.sequences.push(sequence);
        }
        Ok(())
    }

    /// Sequence `seq` of a [T, N, D] block: element (t, seq, d) sits at
    /// `(t * N + seq) * D + d` in C order.
    fn sequence(
        &self,
        f: &[f32],
        l: &[i64],
        (t, n, d): (usize, usize, usize),
        seq: usize,
    ) -> Result<LabelledSequence, String> {
        let mut features = Vec::with_capacity(t);
        let mut labels = Vec::with_capacity(t);
        for step in 0..t {
            let row = step * n + seq;
            let values = f.get(row * d..(row + 1) * d).ok_or("array shorter than its shape")?;
            features.push(values.to_vec());
            let label = *l.get(row).ok_or("array shorter than its shape")?;
            let label = u8::try_from(label).ok().filter(|&v| usize::from(v) <= self.actions).ok_or_else(|| {
                format!("value {label} at step {step} of sequence {seq} is outside 0..={}", self.actions)
            })?;
            labels.push(label);
        }
        Ok(LabelledSequence { features, labels })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::import::pickle::tests::{mutate, XorShift};

    // --- hand-built numpy values ------------------------------------------

    fn global(module: &str, name: &str) -> Value {
        Value::Global { module: module.into(), name: name.into() }
    }

    fn dtype(code: &str, order: &str) -> Value {
        let call = Value::Reduce {
            callable: Box::new(global("numpy", "dtype")),
            args: Box::new(Value::Tuple(vec![Value::Bytes(code.into()), Value::Int(0), Value::Int(1)])),
        };
        let state = Value::Tuple(vec![
            Value::Int(3),
            Value::Bytes(order.into()),
            Value::None,
            Value::None,
            Value::None,
            Value::Int(-1),
            Value::Int(-1),
            Value::Int(0),
        ]);
        Value::Build { object: Box::new(call), state: Box::new(state) }
    }

    /// What numpy's `ndarray.__reduce__` gives under Python 2.
    fn array(dtype: Value, shape: &[usize], fortran: bool, raw: Vec<u8>) -> Value {
        let reconstruct = Value::Reduce {
            callable: Box::new(global("numpy.core.multiarray", "_reconstruct")),
            args: Box::new(Value::Tuple(vec![
                global("numpy", "ndarray"),
                Value::Tuple(vec![Value::Int(0)]),
                Value::Bytes(b"b".to_vec()),
            ])),
        };
        let shape = Value::Tuple(shape.iter().map(|&d| Value::Int(d as i64)).collect());
        let state = Value::Tuple(vec![Value::Int(1), shape, dtype, Value::Bool(fortran), Value::Bytes(raw)]);
        Value::Build { object: Box::new(reconstruct), state: Box::new(state) }
    }

    fn f32_array(shape: &[usize], values: &[f32]) -> Value {
        array(dtype("f4", "<"), shape, false, values.iter().flat_map(|v| v.to_le_bytes()).collect())
    }

    fn i64_array(shape: &[usize], values: &[i64]) -> Value {
        array(dtype("i8", "<"), shape, false, values.iter().flat_map(|v| v.to_le_bytes()).collect())
    }

    fn fold_dict(features: Value, labels: Value, actions: &[&str]) -> Value {
        let actions = Value::List(actions.iter().map(|a| Value::Bytes(a.as_bytes().to_vec())).collect());
        Value::Dict(vec![
            (Value::Bytes(b"labels".to_vec()), labels),
            (Value::Bytes(b"features".to_vec()), features),
            (Value::Bytes(b"actions".to_vec()), actions),
        ])
    }

    #[test]
    fn numpy_protocol2_big_endian_fortran_array() {
        // Python 3, numpy 2.4:
        //   a = np.asfortranarray(np.arange(6, dtype='>i4').reshape(2, 3))
        //   pickle.dumps(a, protocol=2)
        // Raw data is Fortran-ordered (0 3 1 4 2 5) and spelled as
        // _codecs.encode(text, 'latin1'); dtype args are NEWFALSE/NEWTRUE.
        let p = b"\x80\x02cnumpy._core.multiarray\n_reconstruct\nq\x00cnumpy\nndarray\nq\x01K\x00\x85q\x02c_codecs\nencode\nq\x03X\x01\x00\x00\x00bq\x04X\x06\x00\x00\x00latin1q\x05\x86q\x06Rq\x07\x87q\x08Rq\x09(K\x01K\x02K\x03\x86q\ncnumpy\ndtype\nq\x0bX\x02\x00\x00\x00i4q\x0c\x89\x88\x87q\x0dRq\x0e(K\x03X\x01\x00\x00\x00>q\x0fNNNJ\xff\xff\xff\xffJ\xff\xff\xff\xffK\x00tq\x10b\x88h\x03X\x18\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x03\x00\x00\x00\x01\x00\x00\x00\x04\x00\x00\x00\x02\x00\x00\x00\x05q\x11h\x05\x86q\x12Rq\x13tq\x14b.";
        let a = NdArray::from_value(&pickle::parse(p).unwrap()).unwrap();
        assert_eq!(a.shape(), &[2, 3]);
        assert_eq!(a.data(), &ArrayData::I32(vec![0, 1, 2, 3, 4, 5]));
    }

    #[test]
    fn dtypes_and_byte_orders() {
        let f8 = array(dtype("f8", ">"), &[2], false, [1.5f64.to_be_bytes(), (-2.0f64).to_be_bytes()].concat());
        assert_eq!(NdArray::from_value(&f8).unwrap().into_data(), ArrayData::F64(vec![1.5, -2.0]));
        let u1 = array(dtype("u1", "|"), &[3], false, vec![0, 7, 255]);
        assert_eq!(NdArray::from_value(&u1).unwrap().into_data(), ArrayData::U8(vec![0, 7, 255]));
        let b1 = array(dtype("b1", "|"), &[1, 3], false, vec![0, 1, 2]);
        assert_eq!(NdArray::from_value(&b1).unwrap().into_data(), ArrayData::Bool(vec![false, true, true]));
        let i4 = array(dtype("i4", "<"), &[], false, (-5i32).to_le_bytes().to_vec());
        let i4 = NdArray::from_value(&i4).unwrap();
        assert_eq!((i4.shape(), i4.data()), (&[][..], &ArrayData::I32(vec![-5])));
        let empty = array(dtype("f4", "<"), &[0, 13], false, vec![]);
        assert_eq!(NdArray::from_value(&empty).unwrap().data(), &ArrayData::F32(vec![]));
    }

    #[test]
    fn fortran_order_becomes_c_order() {
        // Element (i, j, k) of a [2, 3, 4] Fortran array sits at i + 2j + 6k.
        let raw: Vec<u8> = (0..24u8).collect();
        let a = NdArray::from_value(&array(dtype("u1", "|"), &[2, 3, 4], true, raw)).unwrap();
        let expected: Vec<u8> =
            (0..2u8).flat_map(|i| (0..3u8).flat_map(move |j| (0..4u8).map(move |k| i + 2 * j + 6 * k))).collect();
        assert_eq!(a.into_data(), ArrayData::U8(expected));
    }

    #[test]
    fn unsupported_arrays_are_rejected_clearly() {
        let bad = |v: &Value| NdArray::from_value(v).unwrap_err();
        assert_eq!(bad(&array(dtype("f2", "<"), &[1], false, vec![0, 0])), ArrayError::UnsupportedDtype("f2".into()));
        assert_eq!(
            bad(&array(dtype("f4", "?"), &[1], false, vec![0; 4])),
            ArrayError::UnsupportedByteOrder("?".into(), "float32")
        );
        assert_eq!(
            bad(&array(dtype("f4", "<"), &[2, 2], false, vec![0; 12])),
            ArrayError::SizeMismatch { shape: vec![2, 2], dtype: "float32", expected: 16, got: 12 }
        );
        assert!(matches!(bad(&Value::Int(3)), ArrayError::NotAnArray { .. }));
        assert!(matches!(
            bad(&array(dtype("f4", "<"), &[1 << 62, 8], false, vec![])),
            ArrayError::ShapeOverflow { .. }
        ));
        let Value::Build { object, state } = dtype("f4", "<") else { unreachable!() };
        let Value::Tuple(mut items) = *state else { unreachable!() };
        items[3] = Value::Tuple(vec![]);
        let structured = Value::Build { object, state: Box::new(Value::Tuple(items)) };
        assert_eq!(bad(&array(structured, &[1], false, vec![0; 4])), ArrayError::StructuredDtype);
        let msg = bad(&array(dtype("f2", "<"), &[1], false, vec![0, 0])).to_string();
        assert_eq!(msg, "unsupported dtype \"f2\" (supported: f4 f8 i4 i8 u1 b1)");
    }

    #[test]
    fn train_layout_splits_into_sequences() {
        // T = 2, N = 2, D = 2; the second sequence starts with padding.
        let features = f32_array(&[2, 2, 2], &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0]);
        let labels = i64_array(&[2, 2], &[1, 0, 1, 2]);
        let split = split_from_value(&fold_dict(features, labels, &["end_action", "lchange"])).unwrap();
        assert_eq!(split.actions, ["end_action", "lchange"]);
        assert_eq!(split.feature_dim(), Some(2));
        let seq = |f: Vec<Vec<f32>>, l: Vec<u8>| LabelledSequence { features: f, labels: l };
        assert_eq!(
            split.sequences,
            [
                seq(vec![vec![1.0, 2.0], vec![5.0, 6.0]], vec![1, 1]),
                seq(vec![vec![3.0, 4.0], vec![7.0, 8.0]], vec![0, 2])
            ]
        );
        assert_eq!(split.sequences[1].unpadded(), seq(vec![vec![7.0, 8.0]], vec![2]));
        assert_eq!(split.sequences[0].unpadded(), split.sequences[0]);
    }

    #[test]
    fn test_layout_reads_one_sequence_per_array() {
        let features = Value::List(vec![f32_array(&[1, 1, 2], &[1.0, 2.0]), f32_array(&[1, 1, 2], &[3.0, 4.0])]);
        let labels = Value::List(vec![i64_array(&[1, 1], &[1]), i64_array(&[1, 1], &[2])]);
        let split = split_from_value(&fold_dict(features, labels, &["a", "b"])).unwrap();
        let firsts: Vec<_> = split.sequences.iter().map(|s| (s.features[0].clone(), s.labels.clone())).collect();
        assert_eq!(firsts, [(vec![1.0, 2.0], vec![1]), (vec![3.0, 4.0], vec![2])]);
    }

    #[test]
    fn layout_errors_say_what_was_wrong() {
        let err = |features, labels| split_from_value(&fold_dict(features, labels, &["a"])).unwrap_err().to_string();
        assert_eq!(
            err(i64_array(&[1, 1], &[1]), i64_array(&[1, 1], &[1])),
            "features: expected float32 array of 3 dims, got int64 of 2"
        );
        assert_eq!(
            err(f32_array(&[1, 1, 1], &[0.5]), i64_array(&[1, 1], &[2])),
            "labels: value 2 at step 0 of sequence 0 is outside 0..=1"
        );
        assert_eq!(
            err(f32_array(&[1, 1, 1], &[0.5]), i64_array(&[1, 1, 1], &[1])),
            "labels: expected int64 array of 2 dims, got int64 of 3"
        );
        assert_eq!(
            err(f32_array(&[2, 1, 1], &[0.5, 0.5]), i64_array(&[1, 2], &[1, 1])),
            "labels: expected shape [2, 1] to match features, got [1, 2]"
        );
        let two = Value::List(vec![f32_array(&[1, 1, 1], &[0.5]), f32_array(&[1, 1, 2], &[0.5, 0.5])]);
        let ls = Value::List(vec![i64_array(&[1, 1], &[1]), i64_array(&[1, 1], &[1])]);
        assert_eq!(err(two, ls), "features[1]: expected feature dimension 1 like the earlier arrays, got 2");
        assert_eq!(
            err(Value::Int(1), i64_array(&[1, 1], &[1])),
            "features: expected a numpy array (BUILD of numpy.core.multiarray._reconstruct), got int"
        );
        let no_actions = Value::Dict(vec![(Value::Bytes(b"features".to_vec()), Value::None)]);
        assert_eq!(
            split_from_value(&no_actions).unwrap_err().to_string(),
            "actions: missing; the dict has keys [\"features\"]"
        );
        assert_eq!(split_from_value(&Value::None).unwrap_err().to_string(), "top level: expected a dict, got None");
    }

    #[test]
    fn file_errors_name_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("test_data_1.pik");
        std::fs::write(&path, b"(dp0\nS'a'\n").unwrap();
        let msg = read_fold_file(&path).unwrap_err().to_string();
        assert_eq!(msg, format!("{}: pickle byte 10: input ends before STOP", path.display()));
        let msg = read_fold(dir.path()).unwrap_err().to_string();
        assert_eq!(msg, format!("{}: expected one train_data_*.pik file, found 0", dir.path().display()));
        assert!(read_fold_file(&dir.path().join("missing.pik")).is_err());
    }

    #[test]
    fn mutated_numpy_pickles_never_panic() {
        // Small structure-dense inputs: a protocol-2 array and a protocol-0
        // test-layout fold, so mutations hit opcodes rather than data bytes.
        let proto2 = b"\x80\x02cnumpy._core.multiarray\n_reconstruct\nq\x00cnumpy\nndarray\nq\x01K\x00\x85q\x02c_codecs\nencode\nq\x03X\x01\x00\x00\x00bq\x04X\x06\x00\x00\x00latin1q\x05\x86q\x06Rq\x07\x87q\x08Rq\x09(K\x01K\x02K\x03\x86q\ncnumpy\ndtype\nq\x0bX\x02\x00\x00\x00i4q\x0c\x89\x88\x87q\x0dRq\x0e(K\x03X\x01\x00\x00\x00>q\x0fNNNJ\xff\xff\xff\xffJ\xff\xff\xff\xffK\x00tq\x10b\x88h\x03X\x18\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00\x03\x00\x00\x00\x01\x00\x00\x00\x04\x00\x00\x00\x02\x00\x00\x00\x05q\x11h\x05\x86q\x12Rq\x13tq\x14b.";
        let proto0 = b"(dp1\nS'labels'\np2\n(lp3\ncnumpy.core.multiarray\n_reconstruct\np4\n(cnumpy\nndarray\np5\n(I0\ntS'b'\ntRp6\n(I1\n(I1\nI1\ntcnumpy\ndtype\np7\n(S'i8'\nI0\nI1\ntRp8\n(I3\nS'<'\nNNNI-1\nI-1\nI0\ntbI00\nS'\\x01\\x00\\x00\\x00\\x00\\x00\\x00\\x00'\ntbasS'features'\np9\n(lp10\ng4\n(g5\n(I0\ntS'b'\ntRp11\n(I1\n(I1\nI1\nI1\ntg7\n(S'f4'\nI0\nI1\ntRp12\n(I3\nS'<'\nNNNI-1\nI-1\nI0\ntbI00\nS'\\x00\\x00\\x80?'\ntbasS'actions'\np13\n(lp14\nS'end_action'\nasS'params'\nNs.";
        let split = parse_fold_split(proto0).unwrap();
        assert_eq!(split.sequences, [LabelledSequence { features: vec![vec![1.0]], labels: vec![1] }]);
        let mut rng = XorShift::new(7);
        for round in 0..4000u32 {
            let sample: &[u8] = if round % 2 == 0 { proto2 } else { proto0 };
            let input = mutate(sample, &mut rng);
            let outcome = std::panic::catch_unwind(|| {
                if let Ok(v) = pickle::parse(&input) {
                    let _ = NdArray::from_value(&v);
                    let _ = split_from_value(&v);
                }
            });
            assert!(outcome.is_ok(), "round {round} panicked on {:?}", String::from_utf8_lossy(&input));
        }
    }
}
