//! JUnit XML for CI dashboards: one `<testcase>` per bound per run
//! (classname `<suite>.<run>`, name `<metric> <bound>`), so a dashboard
//! names the exact metric that left its bound.

use super::exec::{fmt_value, Check, RunResult};

fn esc(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            // XML 1.0 has no escape for other control characters.
            c if (c as u32) < 0x20 && !matches!(c, '\n' | '\t' | '\r') => out.push(' '),
            c => out.push(c),
        }
    }
    out
}

pub fn render(suite: &str, results: &[RunResult], checks: &[Check]) -> String {
    let failures = checks.iter().filter(|c| !c.passed).count();
    // A run that failed to produce a summary is an error case of its own,
    // besides its bounds failing.
    let errored: Vec<&RunResult> = results.iter().filter(|r| r.summary.is_none()).collect();
    let tests = checks.len() + errored.len();
    let time: f64 = results.iter().map(|r| r.wall_s).sum();
    let mut x = String::from("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    x += &format!(
        "<testsuites name=\"b4c suite\" tests=\"{tests}\" failures=\"{failures}\" errors=\"{}\" time=\"{time:.3}\">\n",
        errored.len()
    );
    x += &format!(
        "  <testsuite name=\"{}\" tests=\"{tests}\" failures=\"{failures}\" errors=\"{}\" time=\"{time:.3}\">\n",
        esc(suite),
        errored.len()
    );
    for r in &errored {
        x += &format!("    <testcase classname=\"{}.{}\" name=\"run\" time=\"{:.3}\">\n", esc(suite), esc(&r.id), r.wall_s);
        x += &format!("      <error message=\"{}\"/>\n", esc(&r.errors.join("; ")));
        x += "    </testcase>\n";
    }
    for c in checks {
        x += &format!("    <testcase classname=\"{}.{}\" name=\"{} {}\">\n", esc(suite), esc(&c.run), esc(&c.metric), esc(&c.bound));
        if !c.passed {
            let value = c.value.map_or_else(|| "none".to_string(), fmt_value);
            x += &format!("      <failure type=\"bound\" message=\"{}\">value {} bound {}</failure>\n", esc(&c.describe()), esc(&value), esc(&c.bound));
        }
        x += "    </testcase>\n";
    }
    x += "  </testsuite>\n</testsuites>\n";
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn escapes_and_counts() {
        let checks = vec![
            Check { run: "a-s1".into(), metric: "vehicles".into(), bound: ">= 5".into(), value: Some(3.0), passed: false, missing: None },
            Check { run: "a-s1".into(), metric: "episodes".into(), bound: "<= 9".into(), value: Some(3.0), passed: true, missing: None },
        ];
        let x = render("s", &[], &checks);
        assert!(x.contains("tests=\"2\" failures=\"1\""));
        assert!(x.contains("name=\"vehicles &gt;= 5\""));
        assert!(x.contains("message=\"a-s1: vehicles = 3 violates &gt;= 5\""));
        assert_eq!(x.matches("<failure").count(), 1);
    }
}
