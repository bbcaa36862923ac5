//! The `b4c` child processes the suite, the sweep and the generator start:
//! this same binary, run as a subcommand. One way to start one and one way
//! to read how it ended, so every runner reports a child's failure alike.

use std::ffi::OsStr;
use std::process::{Command, Stdio};

/// A command running this binary with `args`.
pub fn b4c<I, S>(args: I) -> Result<Command, String>
where
    I: IntoIterator<Item = S>,
    S: AsRef<OsStr>,
{
    let exe = std::env::current_exe().map_err(|e| format!("cannot find the b4c binary: {e}"))?;
    let mut cmd = Command::new(exe);
    cmd.args(args);
    Ok(cmd)
}

/// Runs `cmd` to the end with no input, and returns its stdout; when it
/// fails, `"{what} failed ({status}): "` and the last line of its stderr,
/// where `b4c` prints its `error: ...`.
pub fn output(cmd: &mut Command, what: &str) -> Result<Vec<u8>, String> {
    let out = cmd
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .output()
        .map_err(|e| format!("cannot start {what}: {e}"))?;
    if !out.status.success() {
        return Err(format!("{what} failed ({}): {}", out.status, last_line(&out.stderr)));
    }
    Ok(out.stdout)
}

/// The last non-empty line of a child's stderr.
fn last_line(stderr: &[u8]) -> String {
    let text = String::from_utf8_lossy(stderr);
    text.lines().rev().find(|l| !l.trim().is_empty()).unwrap_or("(no output)").trim().to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failing_child_is_named_with_its_last_error_line() {
        let mut cmd = Command::new("sh");
        cmd.args(["-c", "echo progress >&2; echo 'error: no such scenario' >&2; echo >&2; exit 3"]);
        let err = output(&mut cmd, "b4c run").expect_err("exit 3 is a failure");
        assert_eq!(err, "b4c run failed (exit status: 3): error: no such scenario");
    }

    #[test]
    fn a_child_that_succeeds_gives_its_stdout() {
        let mut cmd = Command::new("sh");
        cmd.args(["-c", "echo '{\"ok\": 1}'; echo noise >&2"]);
        assert_eq!(output(&mut cmd, "b4c run").expect("exit 0"), b"{\"ok\": 1}\n");
    }

    #[test]
    fn a_child_that_cannot_start_says_so() {
        let err = output(&mut Command::new("/nonexistent/b4c"), "b4c generate").expect_err("no such file");
        assert!(err.starts_with("cannot start b4c generate: "), "{err}");
    }
}
