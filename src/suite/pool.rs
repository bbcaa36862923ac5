//! What the suite and stress runners share about their child processes.

/// The last non-empty line of a child's stderr: where `b4c` prints its
/// `error: ...`.
pub fn last_line(stderr: &[u8]) -> String {
    let text = String::from_utf8_lossy(stderr);
    text.lines().rev().find(|l| !l.trim().is_empty()).unwrap_or("(no output)").trim().to_string()
}
