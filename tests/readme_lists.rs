//! The README's lists of baselines and stress knobs are the enums': every
//! name in order, nothing typed that the code does not know.

use anticipator::baselines::BaselineKind;
use sim::scenario::knobs::Knob;

const README: &str = include_str!("../README.md");

/// The rows of the README table whose header row starts with `header`.
fn table_rows(header: &str) -> Vec<Vec<String>> {
    let start = README.find(header).unwrap_or_else(|| panic!("no table headed {header:?} in the README"));
    README[start..]
        .lines()
        .skip(2)
        .take_while(|l| l.starts_with('|'))
        .map(|l| l.trim_matches('|').split(" | ").map(|c| c.trim().trim_matches('`').to_string()).collect())
        .collect()
}

#[test]
fn the_baseline_table_is_the_enum() {
    let rows = table_rows("| baseline | paper row |");
    let names: Vec<&str> = rows.iter().map(|r| r[0].as_str()).collect();
    assert_eq!(names, BaselineKind::names());
    for row in &rows {
        let kind = BaselineKind::from_name(&row[0]).unwrap();
        let in_paper = BaselineKind::ALL.contains(&kind);
        assert_eq!(row[1], if in_paper { "yes" } else { "no" }, "{}", row[0]);
    }
}

#[test]
fn the_knob_table_is_the_enum() {
    let rows = table_rows("| knob | unit | range |");
    let expected: Vec<Vec<String>> = Knob::ALL
        .iter()
        .map(|k| {
            let (lo, hi) = k.range();
            vec![k.name().to_string(), k.unit().to_string(), format!("{lo} to {hi}")]
        })
        .collect();
    assert_eq!(rows, expected);
}
