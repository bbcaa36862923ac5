//! A small, defensive Python pickle reader.
//!
//! The Brain4Cars folds were written by Python 2 and `serde-pickle` rejects
//! them, so this module runs the pickle virtual machine itself. It never
//! executes anything: `GLOBAL`, `REDUCE`, `BUILD` and `NEWOBJ` are recorded as
//! [`Value`] nodes for an adapter (see `fold_pickle`) to interpret.
//!
//! Supported: every opcode of protocols 0–2 except the persistent-id and
//! extension-registry ones (`PERSID`, `BINPERSID`, `EXT1/2/4`), plus the plain
//! data opcodes of protocols 3–4 (`BINBYTES*`, `SHORT_BINUNICODE`,
//! `BINUNICODE8`, `STACK_GLOBAL`, `MEMOIZE`, `FRAME`). Sets, `NEWOBJ_EX` and
//! protocol 5 buffers are rejected with [`PickleErrorKind::Unsupported`].
//!
//! Safety on hostile input: no panics; a declared length is checked against
//! the bytes left before anything is allocated; the materialised tree is
//! limited in depth ([`MAX_DEPTH`]) and in size (about one node and two
//! payload bytes per input byte), which stops memo-sharing "billion laughs"
//! bombs; reference cycles are reported, not followed.

use std::borrow::Cow;
use std::collections::HashMap;

/// Deepest nesting of containers the reader materialises. The folds need 4.
pub const MAX_DEPTH: usize = 256;

/// Headroom added to the size limits so tiny pickles can still share values.
const SIZE_SLACK: usize = 4096;

/// A decoded pickle, as a tree. Python identity is not kept: an object that
/// the pickle shares through its memo appears as equal copies.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    None,
    Bool(bool),
    Int(i64),
    Float(f64),
    /// Python 2 `str` or Python 3 `bytes`: raw bytes, no encoding implied.
    Bytes(Vec<u8>),
    /// Python 2 `unicode` or Python 3 `str`.
    Str(String),
    List(Vec<Value>),
    Tuple(Vec<Value>),
    /// Pairs in insertion order. A key set twice appears twice; [`Value::get`]
    /// returns the later one, as the Python dict would hold.
    Dict(Vec<(Value, Value)>),
    /// A reference to `module.name`, e.g. `numpy.dtype`.
    Global {
        module: String,
        name: String,
    },
    /// `callable(*args)`, as written by `REDUCE`, `INST` and `OBJ`.
    Reduce {
        callable: Box<Value>,
        args: Box<Value>,
    },
    /// `class.__new__(class, *args)`, as written by `NEWOBJ`.
    NewObj {
        class: Box<Value>,
        args: Box<Value>,
    },
    /// `object.__setstate__(state)` (or a `__dict__` update), from `BUILD`.
    Build {
        object: Box<Value>,
        state: Box<Value>,
    },
}

impl Value {
    /// A short name of the variant, for error messages.
    pub fn type_name(&self) -> &'static str {
        match self {
            Value::None => "None",
            Value::Bool(_) => "bool",
            Value::Int(_) => "int",
            Value::Float(_) => "float",
            Value::Bytes(_) => "bytes",
            Value::Str(_) => "str",
            Value::List(_) => "list",
            Value::Tuple(_) => "tuple",
            Value::Dict(_) => "dict",
            Value::Global { .. } => "global",
            Value::Reduce { .. } => "reduce",
            Value::NewObj { .. } => "newobj",
            Value::Build { .. } => "build",
        }
    }

    /// Looks `key` up in a dict whose keys are text; the last entry wins.
    pub fn get(&self, key: &str) -> Option<&Value> {
        let Value::Dict(pairs) = self else { return None };
        pairs.iter().rev().find(|(k, _)| k.as_text().is_some_and(|k| k == key)).map(|(_, v)| v)
    }

    /// Text of a `Str`, or of `Bytes` read as Latin-1 — what Python 3 does
    /// with Python 2 strings under `pickle.load(f, encoding='latin1')`.
    pub fn as_text(&self) -> Option<Cow<'_, str>> {
        match self {
            Value::Str(s) => Some(Cow::Borrowed(s)),
            Value::Bytes(b) => Some(Cow::Owned(b.iter().map(|&c| char::from(c)).collect())),
            _ => None,
        }
    }

    /// An `Int`, or a `Bool` as 0/1 (Python's `bool` is an `int`).
    pub fn as_int(&self) -> Option<i64> {
        match self {
            Value::Int(i) => Some(*i),
            Value::Bool(b) => Some(i64::from(*b)),
            _ => None,
        }
    }

    /// The elements of a `List` or `Tuple`.
    pub fn items(&self) -> Option<&[Value]> {
        match self {
            Value::List(v) | Value::Tuple(v) => Some(v),
            _ => None,
        }
    }

    /// True for the global `module.name`.
    pub fn is_global(&self, module: &str, name: &str) -> bool {
        matches!(self, Value::Global { module: m, name: n } if m == module && n == name)
    }

    /// Payload bytes a materialised leaf carries, for the size limit.
    fn payload_len(&self) -> usize {
        match self {
            Value::Bytes(b) => b.len(),
            Value::Str(s) => s.len(),
            Value::Global { module, name } => module.len() + name.len(),
            _ => 0,
        }
    }
}

/// Why a pickle could not be read, and where: `offset` is the byte at which
/// the offending opcode starts (or the end of input when it is missing).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("pickle byte {offset}: {kind}")]
pub struct PickleError {
    pub offset: usize,
    pub kind: PickleErrorKind,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PickleErrorKind {
    #[error("input ends inside the argument of {op}")]
    Truncated { op: &'static str },
    #[error("input ends before STOP")]
    NoStop,
    #[error("{op} declares {declared} bytes but only {remaining} remain")]
    LengthBeyondInput { op: &'static str, declared: u64, remaining: usize },
    #[error("unknown opcode byte 0x{byte:02x}")]
    UnknownOpcode { byte: u8 },
    #[error("opcode {op} is not supported by this reader")]
    Unsupported { op: &'static str },
    #[error("{op}: expected {expected}")]
    Malformed { op: &'static str, expected: String },
    #[error("{op}: integer does not fit in 64 bits")]
    IntOutOfRange { op: &'static str },
    #[error("{op}: stack underflow (no value above the last MARK)")]
    StackUnderflow { op: &'static str },
    #[error("{op}: no MARK to pop")]
    NoMark { op: &'static str },
    #[error("{op}: memo key {key} was never stored")]
    MissingMemo { op: &'static str, key: u64 },
    #[error("{op}: expected {expected} below the value(s), found {found}")]
    WrongTarget { op: &'static str, expected: &'static str, found: &'static str },
    #[error("STOP: expected exactly one value and no open MARK, found {values} value(s) and {marks} MARK(s)")]
    BadStop { values: usize, marks: usize },
    #[error("the object created here contains itself (reference cycle)")]
    Cycle,
    #[error("nesting deeper than {max} levels")]
    TooDeep { max: usize },
    #[error("the unpickled tree would exceed {limit} {what} (memo sharing blow-up?)")]
    TooLarge { what: &'static str, limit: usize },
}

/// Parses a whole pickle (protocols 0–2, and 3–4 without sets) into a tree.
/// Bytes after `STOP` are ignored, as `pickle.load` ignores them.
pub fn parse(bytes: &[u8]) -> Result<Value, PickleError> {
    let mut vm = Vm::new(bytes);
    let root = vm.run()?;
    Materializer::new(&vm.nodes, bytes.len()).value(root, 0)
}

type NodeId = usize;

/// A VM object. Containers refer to other objects by arena index so that
/// in-place mutation (APPEND, SETITEM, BUILD) is seen through every memo
/// reference, as in Python: the folds memoise each dtype before BUILD sets
/// its byte order, then reuse it with GET.
#[derive(Debug)]
enum Node {
    Leaf(Value),
    List(Vec<NodeId>),
    Tuple(Vec<NodeId>),
    Dict(Vec<(NodeId, NodeId)>),
    Reduce { callable: NodeId, args: NodeId },
    NewObj { class: NodeId, args: NodeId },
    Build { object: NodeId, state: NodeId },
}

#[derive(Debug)]
struct Slot {
    node: Node,
    /// Where the opcode that made the node starts, for materialising errors.
    offset: usize,
}

struct Vm<'a> {
    input: &'a [u8],
    pos: usize,
    /// Start of the opcode being executed, and its name, for errors.
    op_start: usize,
    op: &'static str,
    nodes: Vec<Slot>,
    stack: Vec<NodeId>,
    /// Stack lengths at each open MARK (Python 3's "metastack").
    marks: Vec<usize>,
    memo: HashMap<u64, NodeId>,
}

/// Control flow of one opcode: go on, or the pickle's result.
enum Step {
    Continue,
    Stop(NodeId),
}

impl<'a> Vm<'a> {
    fn new(input: &'a [u8]) -> Self {
        Vm {
            input,
            pos: 0,
            op_start: 0,
            op: "",
            nodes: Vec::new(),
            stack: Vec::new(),
            marks: Vec::new(),
            memo: HashMap::new(),
        }
    }

    fn run(&mut self) -> Result<NodeId, PickleError> {
        loop {
            self.op_start = self.pos;
            let Some(&byte) = self.input.get(self.pos) else {
                return Err(self.err(PickleErrorKind::NoStop));
            };
            self.pos += 1;
            self.op = opcode_name(byte)
                .ok_or(PickleError { offset: self.op_start, kind: PickleErrorKind::UnknownOpcode { byte } })?;
            if let Step::Stop(root) = self.step(byte)? {
                return Ok(root);
            }
        }
    }

    fn step(&mut self, byte: u8) -> Result<Step, PickleError> {
        match byte {
            b'(' => self.marks.push(self.stack.len()),
            b'.' => return self.stop().map(Step::Stop),
            b'0' => self.pop_or_pop_mark()?,
            b'1' => drop(self.pop_mark()?),
            b'2' => {
                let top = self.top()?;
                self.stack.push(top);
            }
            // Scalars.
            b'N' => self.push_leaf(Value::None),
            0x88 => self.push_leaf(Value::Bool(true)),
            0x89 => self.push_leaf(Value::Bool(false)),
            b'I' => {
                let v = self.int_line()?;
                self.push_leaf(v);
            }
            b'L' => {
                let v = self.long_line()?;
                self.push_leaf(Value::Int(v));
            }
            b'J' => {
                let v = i32::from_le_bytes(self.fixed()?);
                self.push_leaf(Value::Int(i64::from(v)));
            }
            b'K' => {
                let [v] = self.fixed()?;
                self.push_leaf(Value::Int(i64::from(v)));
            }
            b'M' => {
                let v = u16::from_le_bytes(self.fixed()?);
                self.push_leaf(Value::Int(i64::from(v)));
            }
            0x8a => {
                let [n] = self.fixed()?;
                let v = self.long_bytes(u64::from(n))?;
                self.push_leaf(Value::Int(v));
            }
            0x8b => {
                let n = self.length_i32()?;
                let v = self.long_bytes(n)?;
                self.push_leaf(Value::Int(v));
            }
            b'F' => {
                let v = self.float_line()?;
                self.push_leaf(Value::Float(v));
            }
            b'G' => {
                let v = f64::from_be_bytes(self.fixed()?);
                self.push_leaf(Value::Float(v));
            }
            // Byte strings (Python 2 str, Python 3 bytes).
            b'S' => {
                let v = self.string_line()?;
                self.push_leaf(Value::Bytes(v));
            }
            b'U' | b'C' => {
                let [n] = self.fixed()?;
                let v = self.take(u64::from(n))?.to_vec();
                self.push_leaf(Value::Bytes(v));
            }
            b'T' => {
                let n = self.length_i32()?;
                let v = self.take(n)?.to_vec();
                self.push_leaf(Value::Bytes(v));
            }
            b'B' => {
                let n = u32::from_le_bytes(self.fixed()?);
                let v = self.take(u64::from(n))?.to_vec();
                self.push_leaf(Value::Bytes(v));
            }
            0x8e => {
                let n = u64::from_le_bytes(self.fixed()?);
                let v = self.take(n)?.to_vec();
                self.push_leaf(Value::Bytes(v));
            }
            // Text.
            b'V' => {
                let line = self.line()?;
                let v = raw_unicode_escape(line).map_err(|e| self.malformed(e))?;
                self.push_leaf(Value::Str(v));
            }
            0x8c => {
                let [n] = self.fixed()?;
                self.utf8_payload(u64::from(n))?;
            }
            b'X' => {
                let n = u32::from_le_bytes(self.fixed()?);
                self.utf8_payload(u64::from(n))?;
            }
            0x8d => {
                let n = u64::from_le_bytes(self.fixed()?);
                self.utf8_payload(n)?;
            }
            // Containers.
            b']' => self.push_node(Node::List(Vec::new())),
            b')' => self.push_node(Node::Tuple(Vec::new())),
            b'}' => self.push_node(Node::Dict(Vec::new())),
            b'l' => {
                let items = self.pop_mark()?;
                self.push_node(Node::List(items));
            }
            b't' => {
                let items = self.pop_mark()?;
                self.push_node(Node::Tuple(items));
            }
            0x85..=0x87 => {
                let n = usize::from(byte - 0x84);
                let items = self.pop_n(n)?;
                self.push_node(Node::Tuple(items));
            }
            b'd' => {
                let items = self.pop_mark()?;
                let pairs = self.pairs(items)?;
                self.push_node(Node::Dict(pairs));
            }
            b'a' => {
                let item = self.pop()?;
                self.extend_list(vec![item])?;
            }
            b'e' => {
                let items = self.pop_mark()?;
                self.extend_list(items)?;
            }
            b's' => {
                let value = self.pop()?;
                let key = self.pop()?;
                self.extend_dict(vec![(key, value)])?;
            }
            b'u' => {
                let items = self.pop_mark()?;
                let pairs = self.pairs(items)?;
                self.extend_dict(pairs)?;
            }
            // Memo.
            b'p' => {
                let key = self.decimal_line()?;
                self.put(key)?;
            }
            b'q' => {
                let [key] = self.fixed()?;
                self.put(u64::from(key))?;
            }
            b'r' => {
                let key = u32::from_le_bytes(self.fixed()?);
                self.put(u64::from(key))?;
            }
            0x94 => {
                let key = u64::try_from(self.memo.len()).unwrap_or(u64::MAX);
                self.put(key)?;
            }
            b'g' => {
                let key = self.decimal_line()?;
                self.get(key)?;
            }
            b'h' => {
                let [key] = self.fixed()?;
                self.get(u64::from(key))?;
            }
            b'j' => {
                let key = u32::from_le_bytes(self.fixed()?);
                self.get(u64::from(key))?;
            }
            // Objects: recorded, never executed.
            b'c' => {
                let (module, name) = self.global_lines()?;
                self.push_leaf(Value::Global { module, name });
            }
            0x93 => {
                let name = self.pop_text()?;
                let module = self.pop_text()?;
                self.push_leaf(Value::Global { module, name });
            }
            b'R' => {
                let args = self.pop()?;
                let callable = self.pop()?;
                self.push_node(Node::Reduce { callable, args });
            }
            0x81 => {
                let args = self.pop()?;
                let class = self.pop()?;
                self.push_node(Node::NewObj { class, args });
            }
            b'i' => {
                let (module, name) = self.global_lines()?;
                let items = self.pop_mark()?;
                let callable = self.add_node(Node::Leaf(Value::Global { module, name }));
                let args = self.add_node(Node::Tuple(items));
                self.push_node(Node::Reduce { callable, args });
            }
            b'o' => {
                let mut items = self.pop_mark()?.into_iter();
                let callable = items.next().ok_or_else(|| self.err(PickleErrorKind::StackUnderflow { op: self.op }))?;
                let args = self.add_node(Node::Tuple(items.collect()));
                self.push_node(Node::Reduce { callable, args });
            }
            b'b' => self.build()?,
            // Framing and versions.
            0x80 => {
                let [version] = self.fixed()?;
                if version > 5 {
                    return Err(self.malformed(format!("a protocol version of at most 5, got {version}")));
                }
            }
            0x95 => {
                // Frames only group opcodes for buffered reading; the whole
                // input is in memory, so check the length and read on.
                let n = u64::from_le_bytes(self.fixed()?);
                self.check_length(n)?;
            }
            _ => return Err(self.err(PickleErrorKind::Unsupported { op: self.op })),
        }
        Ok(Step::Continue)
    }

    // --- errors -----------------------------------------------------------

    fn err(&self, kind: PickleErrorKind) -> PickleError {
        PickleError { offset: self.op_start, kind }
    }

    fn malformed(&self, expected: impl Into<String>) -> PickleError {
        self.err(PickleErrorKind::Malformed { op: self.op, expected: expected.into() })
    }

    fn truncated(&self) -> PickleError {
        self.err(PickleErrorKind::Truncated { op: self.op })
    }

    // --- reading arguments ------------------------------------------------

    fn remaining(&self) -> usize {
        self.input.len().saturating_sub(self.pos)
    }

    fn check_length(&self, declared: u64) -> Result<usize, PickleError> {
        let remaining = self.remaining();
        match usize::try_from(declared) {
            Ok(n) if n <= remaining => Ok(n),
            _ => Err(self.err(PickleErrorKind::LengthBeyondInput { op: self.op, declared, remaining })),
        }
    }

    /// `declared` bytes, checked against the input before any allocation.
    fn take(&mut self, declared: u64) -> Result<&'a [u8], PickleError> {
        let n = self.check_length(declared)?;
        let bytes = self.input.get(self.pos..self.pos + n).ok_or_else(|| self.truncated())?;
        self.pos += n;
        Ok(bytes)
    }

    fn fixed<const N: usize>(&mut self) -> Result<[u8; N], PickleError> {
        let bytes =
            self.input.get(self.pos..).and_then(|rest| rest.first_chunk::<N>()).ok_or_else(|| self.truncated())?;
        self.pos += N;
        Ok(*bytes)
    }

    /// A signed 4-byte length (BINSTRING, LONG4); negative ones are invalid.
    fn length_i32(&mut self) -> Result<u64, PickleError> {
        let n = i32::from_le_bytes(self.fixed()?);
        u64::try_from(n).map_err(|_| self.malformed(format!("a non-negative length, got {n}")))
    }

    /// A protocol-0 argument: the bytes up to the next newline, which is eaten.
    fn line(&mut self) -> Result<&'a [u8], PickleError> {
        let rest = self.input.get(self.pos..).unwrap_or_default();
        let Some(len) = rest.iter().position(|&c| c == b'\n') else { return Err(self.truncated()) };
        self.pos += len + 1;
        Ok(rest.get(..len).unwrap_or_default())
    }

    fn text_line(&mut self) -> Result<&'a str, PickleError> {
        let line = self.line()?;
        std::str::from_utf8(line).map_err(|_| self.malformed("a UTF-8 argument line"))
    }

    /// INT: decimal, or `00`/`01`, which Python 2 writes for False/True.
    fn int_line(&mut self) -> Result<Value, PickleError> {
        let text = self.text_line()?;
        match text {
            "00" => Ok(Value::Bool(false)),
            "01" => Ok(Value::Bool(true)),
            _ => self.parse_i64(text).map(Value::Int),
        }
    }

    /// LONG: decimal with Python 2's trailing `L`.
    fn long_line(&mut self) -> Result<i64, PickleError> {
        let text = self.text_line()?;
        let text = text.trim();
        self.parse_i64(text.strip_suffix('L').unwrap_or(text))
    }

    fn parse_i64(&self, text: &str) -> Result<i64, PickleError> {
        let text = text.trim();
        let digits = text.strip_prefix(['-', '+']).unwrap_or(text);
        if digits.is_empty() || !digits.bytes().all(|c| c.is_ascii_digit()) {
            return Err(self.malformed(format!("a decimal integer, got {text:?}")));
        }
        text.parse().map_err(|_| self.err(PickleErrorKind::IntOutOfRange { op: self.op }))
    }

    /// A memo key of PUT/GET: a non-negative decimal.
    fn decimal_line(&mut self) -> Result<u64, PickleError> {
        let text = self.text_line()?;
        let key = self.parse_i64(text)?;
        u64::try_from(key).map_err(|_| self.malformed(format!("a non-negative memo key, got {key}")))
    }

    fn float_line(&mut self) -> Result<f64, PickleError> {
        let text = self.text_line()?;
        text.trim().parse().map_err(|_| self.malformed(format!("a float literal, got {text:?}")))
    }

    /// STRING: a quoted Python `repr`, undone like `codecs.escape_decode`.
    fn string_line(&mut self) -> Result<Vec<u8>, PickleError> {
        let line = self.line()?;
        let inner = match line {
            [q, inner @ .., last] if (*q == b'\'' || *q == b'"') && q == last => inner,
            _ => return Err(self.malformed("a string in matching single or double quotes")),
        };
        unescape_string(inner).map_err(|e| self.malformed(e))
    }

    fn global_lines(&mut self) -> Result<(String, String), PickleError> {
        let module = self.text_line()?.to_owned();
        let name = self.text_line()?.to_owned();
        Ok((module, name))
    }

    /// LONG1/LONG4: little-endian two's complement of `n` bytes.
    fn long_bytes(&mut self, n: u64) -> Result<i64, PickleError> {
        let bytes = self.take(n)?;
        decode_twos_complement(bytes).ok_or_else(|| self.err(PickleErrorKind::IntOutOfRange { op: self.op }))
    }

    fn utf8_payload(&mut self, n: u64) -> Result<(), PickleError> {
        let bytes = self.take(n)?;
        let text = std::str::from_utf8(bytes).map_err(|_| self.malformed("UTF-8 text"))?;
        self.push_leaf(Value::Str(text.to_owned()));
        Ok(())
    }

    // --- the stack --------------------------------------------------------

    fn add_node(&mut self, node: Node) -> NodeId {
        self.nodes.push(Slot { node, offset: self.op_start });
        self.nodes.len() - 1
    }

    fn push_node(&mut self, node: Node) {
        let id = self.add_node(node);
        self.stack.push(id);
    }

    fn push_leaf(&mut self, value: Value) {
        self.push_node(Node::Leaf(value));
    }

    /// Values below the last MARK are out of reach, as in Python 3.
    fn floor(&self) -> usize {
        self.marks.last().copied().unwrap_or(0)
    }

    fn top(&self) -> Result<NodeId, PickleError> {
        match self.stack.last() {
            Some(&id) if self.stack.len() > self.floor() => Ok(id),
            _ => Err(self.err(PickleErrorKind::StackUnderflow { op: self.op })),
        }
    }

    fn pop(&mut self) -> Result<NodeId, PickleError> {
        let id = self.top()?;
        self.stack.pop();
        Ok(id)
    }

    fn pop_n(&mut self, n: usize) -> Result<Vec<NodeId>, PickleError> {
        let start = self.stack.len().checked_sub(n).filter(|&s| s >= self.floor());
        let start = start.ok_or_else(|| self.err(PickleErrorKind::StackUnderflow { op: self.op }))?;
        Ok(self.stack.split_off(start))
    }

    fn pop_mark(&mut self) -> Result<Vec<NodeId>, PickleError> {
        let mark = self.marks.pop().ok_or_else(|| self.err(PickleErrorKind::NoMark { op: self.op }))?;
        // `pop` never goes below the floor, so `mark <= len`; `min` keeps
        // `split_off` from panicking even if that ever broke.
        Ok(self.stack.split_off(mark.min(self.stack.len())))
    }

    /// POP drops the top value, or the last MARK when nothing is above it.
    fn pop_or_pop_mark(&mut self) -> Result<(), PickleError> {
        if self.stack.len() > self.floor() {
            self.stack.pop();
            Ok(())
        } else {
            self.pop_mark().map(drop)
        }
    }

    fn pop_text(&mut self) -> Result<String, PickleError> {
        let id = self.pop()?;
        match self.nodes.get(id).map(|s| &s.node) {
            Some(Node::Leaf(Value::Str(s))) => Ok(s.clone()),
            _ => Err(self.malformed("a str module or name on the stack")),
        }
    }

    fn pairs(&self, items: Vec<NodeId>) -> Result<Vec<(NodeId, NodeId)>, PickleError> {
        if !items.len().is_multiple_of(2) {
            return Err(self.malformed(format!("key/value pairs, got an odd number ({}) of values", items.len())));
        }
        let mut it = items.into_iter();
        let mut pairs = Vec::with_capacity(it.len() / 2);
        while let (Some(k), Some(v)) = (it.next(), it.next()) {
            pairs.push((k, v));
        }
        Ok(pairs)
    }

    fn target_name(&self, id: NodeId) -> &'static str {
        match self.nodes.get(id).map(|s| &s.node) {
            Some(Node::Leaf(v)) => v.type_name(),
            Some(Node::List(_)) => "list",
            Some(Node::Tuple(_)) => "tuple",
            Some(Node::Dict(_)) => "dict",
            Some(Node::Reduce { .. }) => "reduce",
            Some(Node::NewObj { .. }) => "newobj",
            Some(Node::Build { .. }) => "build",
            None => "nothing",
        }
    }

    fn extend_list(&mut self, items: Vec<NodeId>) -> Result<(), PickleError> {
        let target = self.top()?;
        if let Some(Slot { node: Node::List(list), .. }) = self.nodes.get_mut(target) {
            list.extend(items);
            return Ok(());
        }
        let found = self.target_name(target);
        Err(self.err(PickleErrorKind::WrongTarget { op: self.op, expected: "a list", found }))
    }

    fn extend_dict(&mut self, pairs: Vec<(NodeId, NodeId)>) -> Result<(), PickleError> {
        let target = self.top()?;
        if let Some(Slot { node: Node::Dict(dict), .. }) = self.nodes.get_mut(target) {
            dict.extend(pairs);
            return Ok(());
        }
        let found = self.target_name(target);
        Err(self.err(PickleErrorKind::WrongTarget { op: self.op, expected: "a dict", found }))
    }

    /// BUILD updates the object in place, so the object's arena slot becomes
    /// the Build node and its old content moves to a fresh slot.
    fn build(&mut self) -> Result<(), PickleError> {
        let state = self.pop()?;
        let target = self.top()?;
        let moved = self.nodes.len();
        let build = Slot { node: Node::Build { object: moved, state }, offset: self.op_start };
        let Some(slot) = self.nodes.get_mut(target) else {
            return Err(self.err(PickleErrorKind::StackUnderflow { op: self.op }));
        };
        let object = std::mem::replace(slot, build);
        self.nodes.push(object);
        Ok(())
    }

    fn put(&mut self, key: u64) -> Result<(), PickleError> {
        let id = self.top()?;
        self.memo.insert(key, id);
        Ok(())
    }

    fn get(&mut self, key: u64) -> Result<(), PickleError> {
        let id = *self.memo.get(&key).ok_or_else(|| self.err(PickleErrorKind::MissingMemo { op: self.op, key }))?;
        self.stack.push(id);
        Ok(())
    }

    fn stop(&mut self) -> Result<NodeId, PickleError> {
        match (self.stack.as_slice(), self.marks.len()) {
            ([root], 0) => Ok(*root),
            (values, marks) => Err(self.err(PickleErrorKind::BadStop { values: values.len(), marks })),
        }
    }
}

/// Names of the opcodes this reader knows (supported or not), by byte.
fn opcode_name(byte: u8) -> Option<&'static str> {
    Some(match byte {
        b'(' => "MARK",
        b'.' => "STOP",
        b'0' => "POP",
        b'1' => "POP_MARK",
        b'2' => "DUP",
        b'F' => "FLOAT",
        b'I' => "INT",
        b'J' => "BININT",
        b'K' => "BININT1",
        b'L' => "LONG",
        b'M' => "BININT2",
        b'N' => "NONE",
        b'P' => "PERSID",
        b'Q' => "BINPERSID",
        b'R' => "REDUCE",
        b'S' => "STRING",
        b'T' => "BINSTRING",
        b'U' => "SHORT_BINSTRING",
        b'V' => "UNICODE",
        b'X' => "BINUNICODE",
        b'a' => "APPEND",
        b'b' => "BUILD",
        b'c' => "GLOBAL",
        b'd' => "DICT",
        b'}' => "EMPTY_DICT",
        b'e' => "APPENDS",
        b'g' => "GET",
        b'h' => "BINGET",
        b'i' => "INST",
        b'j' => "LONG_BINGET",
        b'l' => "LIST",
        b']' => "EMPTY_LIST",
        b'o' => "OBJ",
        b'p' => "PUT",
        b'q' => "BINPUT",
        b'r' => "LONG_BINPUT",
        b's' => "SETITEM",
        b't' => "TUPLE",
        b')' => "EMPTY_TUPLE",
        b'u' => "SETITEMS",
        b'G' => "BINFLOAT",
        0x80 => "PROTO",
        0x81 => "NEWOBJ",
        0x82 => "EXT1",
        0x83 => "EXT2",
        0x84 => "EXT4",
        0x85 => "TUPLE1",
        0x86 => "TUPLE2",
        0x87 => "TUPLE3",
        0x88 => "NEWTRUE",
        0x89 => "NEWFALSE",
        0x8a => "LONG1",
        0x8b => "LONG4",
        b'B' => "BINBYTES",
        b'C' => "SHORT_BINBYTES",
        0x8c => "SHORT_BINUNICODE",
        0x8d => "BINUNICODE8",
        0x8e => "BINBYTES8",
        0x8f => "EMPTY_SET",
        0x90 => "ADDITEMS",
        0x91 => "FROZENSET",
        0x92 => "NEWOBJ_EX",
        0x93 => "STACK_GLOBAL",
        0x94 => "MEMOIZE",
        0x95 => "FRAME",
        0x96 => "BYTEARRAY8",
        0x97 => "NEXT_BUFFER",
        0x98 => "READONLY_BUFFER",
        _ => return None,
    })
}

/// Little-endian two's complement, as LONG1/LONG4 store it; `None` if the
/// value needs more than 64 bits. Empty means 0.
fn decode_twos_complement(bytes: &[u8]) -> Option<i64> {
    let negative = bytes.last().is_some_and(|&b| b & 0x80 != 0);
    let fill = if negative { 0xff } else { 0x00 };
    // Bytes beyond the eighth must only repeat the sign.
    let (low, high) = bytes.split_at(bytes.len().min(8));
    if high.iter().any(|&b| b != fill) {
        return None;
    }
    let mut buf = [fill; 8];
    buf.iter_mut().zip(low).for_each(|(d, &s)| *d = s);
    let v = i64::from_le_bytes(buf);
    // With more than 8 bytes the sign comes from the extra bytes; the low 8
    // must agree with it or the value overflowed i64.
    (high.is_empty() || (v < 0) == negative).then_some(v)
}

/// Undoes Python's `repr` of a byte string, like `codecs.escape_decode`
/// (Python 2's `string-escape`): `\\ \' \" \a \b \f \n \r \t \v`, `\xhh`,
/// octal `\o` to `\ooo`; unknown escapes stay as written, as Python keeps them.
fn unescape_string(s: &[u8]) -> Result<Vec<u8>, String> {
    let mut out = Vec::with_capacity(s.len());
    let mut rest = s;
    while let Some((&c, tail)) = rest.split_first() {
        rest = tail;
        if c != b'\\' {
            out.push(c);
            continue;
        }
        let Some((&e, tail)) = rest.split_first() else {
            return Err("an escape after the final backslash".to_owned());
        };
        rest = tail;
        match e {
            b'\\' | b'\'' | b'"' => out.push(e),
            b'a' => out.push(0x07),
            b'b' => out.push(0x08),
            b'f' => out.push(0x0c),
            b'n' => out.push(b'\n'),
            b'r' => out.push(b'\r'),
            b't' => out.push(b'\t'),
            b'v' => out.push(0x0b),
            b'\n' => {} // a line continuation
            b'x' => {
                let hex = |i: usize| rest.get(i).and_then(|&h| char::from(h).to_digit(16));
                let (Some(hi), Some(lo)) = (hex(0), hex(1)) else {
                    return Err("two hex digits after \\x".to_owned());
                };
                out.push(u8::try_from(hi * 16 + lo).unwrap_or(0));
                rest = rest.get(2..).unwrap_or_default();
            }
            b'0'..=b'7' => {
                let mut value = u32::from(e - b'0');
                for _ in 0..2 {
                    match rest.split_first() {
                        Some((&d @ b'0'..=b'7', tail)) => {
                            value = value * 8 + u32::from(d - b'0');
                            rest = tail;
                        }
                        _ => break,
                    }
                }
                let byte =
                    u8::try_from(value).map_err(|_| format!("an octal escape of at most \\377, got \\{value:o}"))?;
                out.push(byte);
            }
            other => out.extend_from_slice(&[b'\\', other]),
        }
    }
    Ok(out)
}

/// Python's `raw-unicode-escape`: bytes are Latin-1 code points except
/// `\uXXXX` and `\UXXXXXXXX`, which count only after an odd run of backslashes.
fn raw_unicode_escape(s: &[u8]) -> Result<String, String> {
    let mut out = String::with_capacity(s.len());
    let mut rest = s;
    while let Some((&c, tail)) = rest.split_first() {
        rest = tail;
        if c != b'\\' {
            out.push(char::from(c));
            continue;
        }
        let mut run = 1;
        while let Some((b'\\', tail)) = rest.split_first() {
            run += 1;
            rest = tail;
        }
        let digits = match rest.first() {
            Some(b'u') if run % 2 == 1 => 4,
            Some(b'U') if run % 2 == 1 => 8,
            _ => 0,
        };
        // The escaping backslash is consumed; the others are literal.
        let literal = if digits > 0 { run - 1 } else { run };
        out.extend(std::iter::repeat_n('\\', literal));
        if digits > 0 {
            let hex = rest.get(1..1 + digits).ok_or_else(|| format!("{digits} hex digits after \\u"))?;
            let text = std::str::from_utf8(hex).map_err(|_| "hex digits after \\u".to_owned())?;
            let code = u32::from_str_radix(text, 16).map_err(|_| format!("{digits} hex digits after \\u"))?;
            out.push(char::from_u32(code).ok_or_else(|| format!("a Unicode scalar value, got U+{code:X}"))?);
            rest = rest.get(1 + digits..).unwrap_or_default();
        }
    }
    Ok(out)
}

/// Turns the arena into a [`Value`] tree under depth and size limits.
struct Materializer<'v> {
    nodes: &'v [Slot],
    nodes_left: usize,
    bytes_left: usize,
    node_limit: usize,
    byte_limit: usize,
    on_path: Vec<bool>,
}

impl<'v> Materializer<'v> {
    fn new(nodes: &'v [Slot], input_len: usize) -> Self {
        let node_limit = input_len.saturating_add(SIZE_SLACK);
        let byte_limit = input_len.saturating_mul(2).saturating_add(SIZE_SLACK);
        Materializer {
            nodes,
            nodes_left: node_limit,
            bytes_left: byte_limit,
            node_limit,
            byte_limit,
            on_path: vec![false; nodes.len()],
        }
    }

    fn value(&mut self, id: NodeId, depth: usize) -> Result<Value, PickleError> {
        let nodes = self.nodes;
        // Ids come from the VM, so a miss cannot happen; report it, not panic.
        let slot = nodes.get(id).ok_or(PickleError { offset: 0, kind: PickleErrorKind::Cycle })?;
        let err = |kind| PickleError { offset: slot.offset, kind };
        if depth > MAX_DEPTH {
            return Err(err(PickleErrorKind::TooDeep { max: MAX_DEPTH }));
        }
        self.nodes_left = self
            .nodes_left
            .checked_sub(1)
            .ok_or_else(|| err(PickleErrorKind::TooLarge { what: "nodes", limit: self.node_limit }))?;
        if let Node::Leaf(v) = &slot.node {
            self.bytes_left = self
                .bytes_left
                .checked_sub(v.payload_len())
                .ok_or_else(|| err(PickleErrorKind::TooLarge { what: "payload bytes", limit: self.byte_limit }))?;
            return Ok(v.clone());
        }
        match self.on_path.get_mut(id) {
            Some(flag) if !*flag => *flag = true,
            _ => return Err(err(PickleErrorKind::Cycle)),
        }
        let result = self.compound(&slot.node, depth + 1);
        if let Some(flag) = self.on_path.get_mut(id) {
            *flag = false;
        }
        result
    }

    fn compound(&mut self, node: &Node, depth: usize) -> Result<Value, PickleError> {
        Ok(match node {
            Node::Leaf(v) => v.clone(),
            Node::List(ids) => Value::List(self.values(ids, depth)?),
            Node::Tuple(ids) => Value::Tuple(self.values(ids, depth)?),
            Node::Dict(pairs) => {
                let mut out = Vec::with_capacity(pairs.len());
                for &(k, v) in pairs {
                    out.push((self.value(k, depth)?, self.value(v, depth)?));
                }
                Value::Dict(out)
            }
            Node::Reduce { callable, args } => {
                Value::Reduce { callable: self.boxed(*callable, depth)?, args: self.boxed(*args, depth)? }
            }
            Node::NewObj { class, args } => {
                Value::NewObj { class: self.boxed(*class, depth)?, args: self.boxed(*args, depth)? }
            }
            Node::Build { object, state } => {
                Value::Build { object: self.boxed(*object, depth)?, state: self.boxed(*state, depth)? }
            }
        })
    }

    fn boxed(&mut self, id: NodeId, depth: usize) -> Result<Box<Value>, PickleError> {
        self.value(id, depth).map(Box::new)
    }

    fn values(&mut self, ids: &[NodeId], depth: usize) -> Result<Vec<Value>, PickleError> {
        ids.iter().map(|&id| self.value(id, depth)).collect()
    }
}

#[cfg(test)]
mod mutation;

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    pub(crate) use super::mutation::{mutate, XorShift};

    fn bytes(b: &[u8]) -> Value {
        Value::Bytes(b.to_vec())
    }

    fn kind(input: &[u8]) -> (usize, PickleErrorKind) {
        let e = parse(input).expect_err("input should be rejected");
        (e.offset, e.kind)
    }

    // Every expected value below was checked with Python 3:
    // pickle.loads(data, encoding='bytes').

    #[test]
    fn protocol0_scalars_in_a_list() {
        let v = parse(b"(lp0\nI1\naI-2\naI00\naI01\naF1.5\naS'ab'\naNa.").unwrap();
        let expected = vec![
            Value::Int(1),
            Value::Int(-2),
            Value::Bool(false),
            Value::Bool(true),
            Value::Float(1.5),
            bytes(b"ab"),
            Value::None,
        ];
        assert_eq!(v, Value::List(expected));
    }

    #[test]
    fn protocol0_dict_and_nested_list() {
        let v = parse(b"(dp0\nS'a'\np1\nI1\nsS'b'\np2\n(lp3\nI2\naI3\nas.").unwrap();
        let expected = Value::Dict(vec![
            (bytes(b"a"), Value::Int(1)),
            (bytes(b"b"), Value::List(vec![Value::Int(2), Value::Int(3)])),
        ]);
        assert_eq!(v, expected);
        assert_eq!(v.get("b").and_then(Value::items).map(<[Value]>::len), Some(2));
    }

    #[test]
    fn protocol0_long_float_and_big_ints() {
        assert_eq!(parse(b"L12345678901234L\n.").unwrap(), Value::Int(12_345_678_901_234));
        assert_eq!(parse(b"F-2.5e3\n.").unwrap(), Value::Float(-2500.0));
        assert_eq!(parse(b"I-9223372036854775808\n.").unwrap(), Value::Int(i64::MIN));
        assert_eq!(kind(b"L99999999999999999999L\n."), (0, PickleErrorKind::IntOutOfRange { op: "LONG" }));
        assert!(matches!(kind(b"Iabc\n."), (0, PickleErrorKind::Malformed { op: "INT", .. })));
        assert!(matches!(kind(b"Fpi\n."), (0, PickleErrorKind::Malformed { op: "FLOAT", .. })));
    }

    #[test]
    fn protocol0_string_escapes() {
        // Python's repr escapes, octal, and an unknown escape kept verbatim.
        let v = parse(b"S'a\\x41\\n\\\\\\'\\t\\101\\0z\\q'\n.").unwrap();
        assert_eq!(v, bytes(b"aA\n\\'\tA\x00z\\q"));
        // repr switches to double quotes when the text holds a single quote.
        assert_eq!(parse(b"S\"it's\"\n.").unwrap(), bytes(b"it's"));
        assert_eq!(parse(b"S'\\a\\b\\f\\v\\r\\\"'\n.").unwrap(), bytes(b"\x07\x08\x0c\x0b\r\""));
        // Raw high bytes pass through (Python 2 never writes them, but may).
        assert_eq!(parse(b"S'\xe9'\n.").unwrap(), bytes(b"\xe9"));
    }

    #[test]
    fn protocol0_bad_strings() {
        for bad in [&b"Sabc\n."[..], b"S'abc\"\n.", b"S'\n.", b"S'\\xZZ'\n.", b"S'ab\\'\n.", b"S'\\400'\n."] {
            assert!(
                matches!(kind(bad), (0, PickleErrorKind::Malformed { op: "STRING", .. })),
                "{:?}",
                String::from_utf8_lossy(bad)
            );
        }
    }

    #[test]
    fn protocol0_unicode_raw_escape() {
        // An escape counts only after an odd run of backslashes.
        let v = parse(b"Vcaf\\u00e9 \\\\u0041 \\U0001F600\n.").unwrap();
        assert_eq!(v, Value::Str("café \\\\u0041 \u{1F600}".to_owned()));
        assert!(matches!(kind(b"V\\u00\n."), (0, PickleErrorKind::Malformed { op: "UNICODE", .. })));
        assert!(matches!(kind(b"V\\UFFFFFFFF\n."), (0, PickleErrorKind::Malformed { op: "UNICODE", .. })));
    }

    #[test]
    fn memo_keeps_identity_through_mutation() {
        // The list is memoised while empty and appended to afterwards; GET
        // must see the appended item, as in Python: ([1], [1]).
        let v = parse(b"((lp0\nI1\nag0\nt.").unwrap();
        let one = Value::List(vec![Value::Int(1)]);
        assert_eq!(v, Value::Tuple(vec![one.clone(), one]));
    }

    #[test]
    fn build_updates_memoised_object_in_place() {
        // The folds memoise each dtype before BUILD gives it its byte order,
        // then GET it for later arrays; both copies must carry the state.
        let v = parse(b"(cnumpy\ndtype\np0\n(S'f4'\ntRp1\n(I3\nS'<'\ntbg1\nt.").unwrap();
        let built = Value::Build {
            object: Box::new(Value::Reduce {
                callable: Box::new(Value::Global { module: "numpy".into(), name: "dtype".into() }),
                args: Box::new(Value::Tuple(vec![bytes(b"f4")])),
            }),
            state: Box::new(Value::Tuple(vec![Value::Int(3), bytes(b"<")])),
        };
        assert_eq!(v, Value::Tuple(vec![built.clone(), built]));
    }

    #[test]
    fn marks_pop_dup_and_inst() {
        // POP drops the memoised list, the GET brings it back: [1, 2].
        assert_eq!(parse(b"(I1\nI2\nlp0\n0g0\n.").unwrap(), Value::List(vec![Value::Int(1), Value::Int(2)]));
        // POP_MARK discards everything above the mark; DUP shares the top.
        assert_eq!(parse(b"(N(I1\nI2\n12t.").unwrap(), Value::Tuple(vec![Value::None, Value::None]));
        // POP with nothing above the mark pops the mark itself.
        assert_eq!(parse(b"N(0.").unwrap(), Value::None);
        let v = parse(b"(I7\nimod\nCls\n.").unwrap();
        let Value::Reduce { callable, args } = v else { panic!("INST should give a Reduce, got {v:?}") };
        assert!(callable.is_global("mod", "Cls"));
        assert_eq!(*args, Value::Tuple(vec![Value::Int(7)]));
        let v = parse(b"(cmod\nCls\nI7\no.").unwrap();
        assert!(matches!(v, Value::Reduce { ref callable, .. } if callable.is_global("mod", "Cls")));
    }

    #[test]
    fn protocol2_ints_bools_and_appends() {
        let v = parse(b"\x80\x02]q\x00(K\x01M\x00\x01J\xff\xff\xff\xff\x8a\x01\x80\x8a\x00\x88\x89N)e.").unwrap();
        let expected = vec![
            Value::Int(1),
            Value::Int(256),
            Value::Int(-1),
            Value::Int(-128),
            Value::Int(0),
            Value::Bool(true),
            Value::Bool(false),
            Value::None,
            Value::Tuple(vec![]),
        ];
        assert_eq!(v, Value::List(expected));
    }

    #[test]
    fn protocol2_long_edges() {
        // Nine bytes that still fit in i64, and 2**63, which does not.
        assert_eq!(parse(b"\x8a\x09\xff\xff\xff\xff\xff\xff\xff\xff\xff.").unwrap(), Value::Int(-1));
        let two_pow_63 = b"\x8a\x09\x00\x00\x00\x00\x00\x00\x00\x80\x00.";
        assert_eq!(kind(two_pow_63), (0, PickleErrorKind::IntOutOfRange { op: "LONG1" }));
        assert_eq!(parse(b"\x8b\x02\x00\x00\x00\x00\x01.").unwrap(), Value::Int(256));
        assert!(matches!(kind(b"\x8b\xff\xff\xff\xff."), (0, PickleErrorKind::Malformed { op: "LONG4", .. })));
    }

    #[test]
    fn protocol2_tuples_dicts_strings_and_memo() {
        let v = parse(b"\x80\x02K\x01\x85K\x01K\x02\x86K\x01K\x02K\x03\x87\x87.").unwrap();
        let t = |n: i64| Value::Tuple((1..=n).map(Value::Int).collect());
        assert_eq!(v, Value::Tuple(vec![t(1), t(2), t(3)]));

        let v = parse(b"\x80\x02}q\x00(U\x01aK\x01X\x02\x00\x00\x00\xc3\xa9G?\xf8\x00\x00\x00\x00\x00\x00u.").unwrap();
        let expected = Value::Dict(vec![(bytes(b"a"), Value::Int(1)), (Value::Str("é".into()), Value::Float(1.5))]);
        assert_eq!(v, expected);

        let v = parse(b"\x80\x02T\x03\x00\x00\x00abcr\x00\x01\x00\x00j\x00\x01\x00\x00\x86.").unwrap();
        assert_eq!(v, Value::Tuple(vec![bytes(b"abc"), bytes(b"abc")]));

        assert_eq!(parse(b"}K\x01K\x02s.").unwrap(), Value::Dict(vec![(Value::Int(1), Value::Int(2))]));
    }

    #[test]
    fn protocol2_newobj_and_reduce() {
        let v = parse(b"\x80\x02cmod\nCls\nq\x00)\x81q\x01}b.").unwrap();
        let Value::Build { object, state } = v else { panic!("expected a Build, got {v:?}") };
        assert_eq!(*state, Value::Dict(vec![]));
        assert!(matches!(*object, Value::NewObj { ref class, .. } if class.is_global("mod", "Cls")));
    }

    #[test]
    fn protocol4_frames_memoize_and_stack_global() {
        // pickle.dumps(("ab", b"cd", collections.OrderedDict), protocol=4)
        let p = b"\x80\x04\x95+\x00\x00\x00\x00\x00\x00\x00\x8c\x02ab\x94C\x02cd\x94\x8c\x0bcollections\x94\x8c\x0bOrderedDict\x94\x93\x94\x87\x94.";
        let expected = Value::Tuple(vec![
            Value::Str("ab".into()),
            bytes(b"cd"),
            Value::Global { module: "collections".into(), name: "OrderedDict".into() },
        ]);
        assert_eq!(parse(p).unwrap(), expected);
        assert_eq!(kind(b"\x8f."), (0, PickleErrorKind::Unsupported { op: "EMPTY_SET" }));
    }

    #[test]
    fn trailing_bytes_after_stop_are_ignored() {
        assert_eq!(parse(b"N.garbage").unwrap(), Value::None);
    }

    #[test]
    fn errors_carry_offsets() {
        use PickleErrorKind as K;
        assert_eq!(kind(b"(lp0\nI1"), (5, K::Truncated { op: "INT" }));
        assert_eq!(kind(b"N"), (1, K::NoStop));
        assert_eq!(kind(b""), (0, K::NoStop));
        assert_eq!(kind(b"NJ\x01\x00"), (1, K::Truncated { op: "BININT" }));
        assert_eq!(
            kind(b"T\xff\xff\xff\x7f"),
            (0, K::LengthBeyondInput { op: "BINSTRING", declared: 0x7fff_ffff, remaining: 0 })
        );
        assert_eq!(
            kind(b"NX\x05\x00\x00\x00ab"),
            (1, K::LengthBeyondInput { op: "BINUNICODE", declared: 5, remaining: 2 })
        );
        assert_eq!(kind(b"N\xff."), (1, K::UnknownOpcode { byte: 0xff }));
        assert_eq!(kind(b"a."), (0, K::StackUnderflow { op: "APPEND" }));
        assert_eq!(kind(b"](a."), (2, K::StackUnderflow { op: "APPEND" }));
        assert_eq!(kind(b"t."), (0, K::NoMark { op: "TUPLE" }));
        assert_eq!(kind(b"g5\n."), (0, K::MissingMemo { op: "GET", key: 5 }));
        assert_eq!(kind(b"NNa."), (2, K::WrongTarget { op: "APPEND", expected: "a list", found: "None" }));
        assert_eq!(kind(b"NN."), (2, K::BadStop { values: 2, marks: 0 }));
        assert_eq!(kind(b"N(."), (2, K::BadStop { values: 1, marks: 1 }));
        assert_eq!(kind(b"P1\n."), (0, K::Unsupported { op: "PERSID" }));
        assert_eq!(
            kind(b"\x80\x09."),
            (0, K::Malformed { op: "PROTO", expected: "a protocol version of at most 5, got 9".into() })
        );
        assert!(matches!(kind(b"(NNNd."), (4, K::Malformed { op: "DICT", .. })));
    }

    #[test]
    fn error_messages_name_offset_and_expectation() {
        let e = parse(b"(lp0\nI1").unwrap_err();
        assert_eq!(e.to_string(), "pickle byte 5: input ends inside the argument of INT");
        let e = parse(b"NNa.").unwrap_err();
        assert_eq!(e.to_string(), "pickle byte 2: APPEND: expected a list below the value(s), found None");
    }

    #[test]
    fn cycles_are_reported_not_followed() {
        // l = []; l.append(l)
        assert_eq!(kind(b"\x80\x02]q\x00h\x00a."), (2, PickleErrorKind::Cycle));
    }

    #[test]
    fn nesting_is_limited() {
        let depth = MAX_DEPTH + 10;
        let mut p = vec![b']'; depth];
        p.extend(std::iter::repeat_n(b'a', depth - 1));
        p.push(b'.');
        assert!(matches!(kind(&p).1, PickleErrorKind::TooDeep { max: MAX_DEPTH }));
        // Within the limit the same shape is fine.
        let mut p = vec![b']'; 100];
        p.extend(std::iter::repeat_n(b'a', 99));
        p.push(b'.');
        assert!(parse(&p).is_ok());
    }

    #[test]
    fn memo_sharing_bombs_are_bounded() {
        // x0 = None; x(i+1) = (xi, xi): 2**60 leaves from ~300 bytes.
        let mut p = b"\x80\x02Nq\x000".to_vec();
        for i in 0..60u8 {
            p.extend_from_slice(&[b'h', i, b'h', i, 0x86, b'q', i + 1, b'0']);
        }
        p.extend_from_slice(b"h\x3c.");
        let k = kind(&p).1;
        assert!(matches!(k, PickleErrorKind::TooLarge { what: "nodes", .. }), "{k:?}");
        // The same with a 1 kB string: payload bytes run out first.
        let mut p = b"\x80\x02T\x00\x04\x00\x00".to_vec();
        p.extend(std::iter::repeat_n(b'x', 1024));
        p.extend_from_slice(b"q\x000");
        for i in 0..20u8 {
            p.extend_from_slice(&[b'h', i, b'h', i, 0x86, b'q', i + 1, b'0']);
        }
        p.extend_from_slice(b"h\x14.");
        assert!(matches!(kind(&p).1, PickleErrorKind::TooLarge { what: "payload bytes", .. }));
    }

    /// Protocol 0 and 2 samples covering most opcodes, for the sweeps below.
    const SAMPLES: &[&[u8]] = &[
        b"(dp0\nS'a'\np1\nI1\nsS'b'\np2\n(lp3\nI2\naF1.5\naV\\u00e9\naL5L\naI01\naNag1\nas.",
        b"\x80\x02}q\x00(U\x01aK\x01X\x02\x00\x00\x00\xc3\xa9G?\xf8\x00\x00\x00\x00\x00\x00u.",
        b"\x80\x02]q\x00(K\x01M\x00\x01J\xff\xff\xff\xff\x8a\x01\x80\x8a\x00\x88\x89N)e.",
        b"\x80\x02cmod\nCls\nq\x00)\x81q\x01}b\x85h\x00\x86.",
    ];

    #[test]
    fn every_truncation_is_an_error_within_the_input() {
        for sample in SAMPLES {
            assert!(parse(sample).is_ok(), "{:?}", parse(sample));
            for len in 0..sample.len() {
                let e = parse(&sample[..len]).expect_err("a truncated pickle must fail");
                assert!(e.offset <= len, "offset {} beyond prefix {len}: {e}", e.offset);
            }
        }
    }

    #[test]
    fn mutations_never_panic() {
        let mut rng = XorShift::new(0x5eed);
        for round in 0..4000 {
            let sample = SAMPLES[round % SAMPLES.len()];
            let input = mutate(sample, &mut rng);
            if let Err(e) = parse(&input) {
                assert!(e.offset <= input.len(), "offset {} beyond {} bytes: {e}", e.offset, input.len());
            }
        }
    }
}
