//! Dry run of SUMO's start in a child process.
//!
//! Why: libsumo runs SUMO inside our process, and SUMO 1.28 does not always
//! fail gracefully at load time. A truncated or empty network file
//! (`<net></net>`) makes SUMO segfault, in the `sumo` binary and in libsumo
//! alike, which would take b4c down with no message. And for a missing
//! network file libsumo only raises `TraCIException("Process Error")`, SUMO's
//! real message going to stderr. So before the in-process start, the `sumo`
//! binary loads the same arguments with `--begin B --end B` (it loads the
//! network and the first routes, then stops); a non-zero exit or a signal
//! becomes [`SumoError::Rejected`] carrying what SUMO printed.
//!
//! Cost: the network is loaded twice (tens of milliseconds for the test grid).

use std::process::{Output, Stdio};

use super::error::{one_line, SumoError};
use super::tools::SumoTools;

/// Run the dry start; `Ok` if SUMO loaded the arguments and exited 0.
pub(crate) fn check(tools: &SumoTools, args: &[String]) -> Result<(), SumoError> {
    let output = tools
        .command(tools.sumo())
        .args(dry_run_args(args))
        .stdin(Stdio::null())
        .output()
        .map_err(|e| SumoError::Io {
            what: format!("cannot run {}", tools.sumo().display()),
            message: e.to_string(),
        })?;
    if output.status.success() {
        return Ok(());
    }
    Err(SumoError::Rejected {
        status: describe_status(&output),
        message: sumo_message(&output),
    })
}

/// The caller's arguments with `--begin`/`--end` replaced by `--begin B
/// --end B`, B being the caller's begin (0 if none on the command line).
/// Both are replaced, not added: SUMO refuses an option given twice, and an
/// end before the begin. Setting begin too covers a begin in a `-c` config
/// file, which the command line overrides.
pub(crate) fn dry_run_args(args: &[String]) -> Vec<String> {
    let mut kept = Vec::with_capacity(args.len() + 4);
    let mut begin = "0".to_string();
    let mut i = 0;
    while i < args.len() {
        let arg = args[i].as_str();
        let (name, inline) = match arg.split_once('=') {
            Some((n, v)) if n.starts_with("--") => (n, Some(v)),
            _ => (arg, None),
        };
        let is_begin = matches!(name, "-b" | "--begin");
        let is_end = matches!(name, "-e" | "--end");
        if is_begin || is_end {
            let value = match inline {
                Some(v) => Some(v.to_string()),
                None => {
                    i += 1;
                    args.get(i).cloned()
                }
            };
            if let (true, Some(v)) = (is_begin, value) {
                begin = v;
            }
        } else {
            kept.push(args[i].clone());
        }
        i += 1;
    }
    kept.extend(["--begin".into(), begin.clone(), "--end".into(), begin]);
    kept
}

fn describe_status(output: &Output) -> String {
    #[cfg(unix)]
    {
        use std::os::unix::process::ExitStatusExt;
        if let Some(signal) = output.status.signal() {
            let name = match signal {
                6 => " (SIGABRT)",
                11 => " (SIGSEGV)",
                _ => "",
            };
            return format!(
                "sumo crashed with signal {signal}{name}; in-process it would have killed b4c"
            );
        }
    }
    match output.status.code() {
        Some(code) => format!("sumo exit status {code}"),
        None => "sumo ended abnormally".into(),
    }
}

/// SUMO's error lines (it prints "Error: ..." to stderr, and a closing
/// "Quitting (on error)." that says nothing).
fn sumo_message(output: &Output) -> String {
    let stderr = String::from_utf8_lossy(&output.stderr);
    let text = stderr
        .lines()
        .filter(|l| !l.trim().is_empty() && l.trim() != "Quitting (on error).")
        .collect::<Vec<_>>()
        .join(" ");
    let text = one_line(&text);
    if text.is_empty() {
        "SUMO printed no error message".into()
    } else {
        text
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn strings(args: &[&str]) -> Vec<String> {
        args.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn dry_run_replaces_begin_and_end() {
        assert_eq!(
            dry_run_args(&strings(&[
                "-n",
                "a.net.xml",
                "--end",
                "100",
                "--step-length",
                "0.04"
            ])),
            strings(&[
                "-n",
                "a.net.xml",
                "--step-length",
                "0.04",
                "--begin",
                "0",
                "--end",
                "0"
            ])
        );
        assert_eq!(
            dry_run_args(&strings(&["-b", "30", "-c", "x.sumocfg", "--end=90"])),
            strings(&["-c", "x.sumocfg", "--begin", "30", "--end", "30"])
        );
        assert_eq!(
            dry_run_args(&strings(&["--begin=5", "-n", "n"])),
            strings(&["-n", "n", "--begin", "5", "--end", "5"])
        );
    }
}
