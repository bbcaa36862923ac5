//! The paper's figures from `b4c paper` rows: macro F1 against the
//! threshold per setting (each model's mean test curve over folds), and
//! each model's confusion matrix per setting (summed over folds), as PNG.
//!
//! Text is drawn with plotters' `ab_glyph` backend from DejaVu Sans
//! embedded in the binary (the `dejavu` crate), so rendering needs no
//! fontconfig and no system fonts: CI machines and containers without
//! fonts draw the same figures.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use anticipator::scoring::{ConfusionMatrix, SweepPoint};
use anticipator::paper::report::PaperRow;
use anyhow::{anyhow, Result};
use plotters::prelude::*;
use plotters::style::FontStyle;

/// Pixel sizes of the figures (the test checks them).
pub const F1_FIGURE_PX: (u32, u32) = (900, 560);
pub const CONFUSION_FIGURE_PX: (u32, u32) = (640, 600);

const FONT: &str = "sans-serif";

/// One written figure.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    pub file: PathBuf,
    pub title: String,
    pub kind: FigureKind,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FigureKind {
    F1Threshold,
    Confusion,
}

/// Registers the embedded font once per process; plotters looks fonts up
/// by family name when text is drawn.
fn register_font() -> Result<()> {
    static DONE: OnceLock<bool> = OnceLock::new();
    let ok = *DONE.get_or_init(|| {
        let regular = plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular()).is_ok();
        let bold = plotters::style::register_font(FONT, FontStyle::Bold, dejavu::sans::bold()).is_ok();
        regular && bold
    });
    if ok {
        Ok(())
    } else {
        Err(anyhow!("the embedded DejaVu Sans font could not be loaded"))
    }
}

/// A file-name part: letters, digits and `-` (`f-rnn-el+` -> `f-rnn-el-plus`).
fn slug(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            'a'..='z' | 'A'..='Z' | '0'..='9' | '-' => out.push(c.to_ascii_lowercase()),
            '+' => out.push_str("-plus"),
            _ => out.push('_'),
        }
    }
    out
}

/// A model's test curve averaged over folds, point by point on the first
/// fold's threshold grid; a threshold missing from some fold averages the
/// folds that have it. Empty when no fold kept a curve.
pub fn mean_curve(row: &PaperRow) -> Vec<(f64, f64)> {
    let Some(first) = row.per_fold.iter().map(|f| &f.test_curve).find(|c| !c.is_empty()) else { return Vec::new() };
    first
        .iter()
        .filter_map(|p| {
            let at = |c: &[SweepPoint]| c.iter().find(|q| (q.threshold - p.threshold).abs() < 1e-6).map(|q| q.f1_macro);
            let vals: Vec<f64> = row.per_fold.iter().filter_map(|f| at(&f.test_curve)).filter(|v| v.is_finite()).collect();
            (!vals.is_empty()).then(|| (f64::from(p.threshold), vals.iter().sum::<f64>() / vals.len() as f64))
        })
        .collect()
}

/// The confusion matrices of a row's folds added up; `None` when no fold
/// has one, or when folds disagree on the classes (they cannot be added).
pub fn summed_confusion(row: &PaperRow) -> Option<ConfusionMatrix> {
    let mut total: Option<ConfusionMatrix> = None;
    for c in row.per_fold.iter().filter_map(|f| f.confusion.as_ref()) {
        let k = c.classes.len();
        if c.counts.len() != k || c.counts.iter().any(|r| r.len() != k) {
            return None;
        }
        match &mut total {
            None => total = Some(c.clone()),
            Some(t) if t.classes == c.classes => {
                for (tr, cr) in t.counts.iter_mut().zip(&c.counts) {
                    for (a, b) in tr.iter_mut().zip(cr) {
                        *a += b;
                    }
                }
            }
            Some(_) => return None,
        }
    }
    total
}

fn draw_err<E: std::error::Error + Send + Sync>(file: &Path) -> impl FnOnce(DrawingAreaErrorKind<E>) -> anyhow::Error + '_ {
    move |e| anyhow!("drawing {}: {e}", file.display())
}

/// Draw every figure of `rows` into `dir`: one F1-threshold figure per
/// table, setting and protocol (a line per model), and one confusion
/// matrix per row. Rows without curves or matrices (older paper.json
/// files) are skipped, not errors.
pub fn write_figures(rows: &[PaperRow], dir: &Path) -> Result<Vec<Figure>> {
    register_font()?;
    std::fs::create_dir_all(dir).map_err(|e| anyhow!("cannot create {}: {e}", dir.display()))?;
    let mut groups: BTreeMap<(String, String, &'static str), Vec<&PaperRow>> = BTreeMap::new();
    for r in rows {
        groups.entry((r.table.clone(), r.setting.clone(), r.protocol.name())).or_default().push(r);
    }
    let mut figures = Vec::new();
    for ((table, setting, protocol), group) in &groups {
        let curves: Vec<(&str, Vec<(f64, f64)>)> =
            group.iter().map(|r| (r.model.as_str(), mean_curve(r))).filter(|(_, c)| !c.is_empty()).collect();
        if !curves.is_empty() {
            let file = dir.join(format!("f1_threshold_{}_{}_{}.png", slug(table), slug(setting), protocol));
            let title = format!("Macro F1 against threshold: {setting} ({table} folds, {protocol})");
            draw_f1(&file, &title, &curves)?;
            figures.push(Figure { file, title, kind: FigureKind::F1Threshold });
        }
        for r in group {
            if let Some(m) = summed_confusion(r) {
                let file =
                    dir.join(format!("confusion_{}_{}_{}_{}.png", slug(table), slug(setting), protocol, slug(&r.model)));
                let title = format!("{}: {setting} ({table}, {protocol}), {} folds", r.model, r.per_fold.len());
                draw_confusion(&file, &title, &m)?;
                figures.push(Figure { file, title, kind: FigureKind::Confusion });
            }
        }
    }
    Ok(figures)
}

fn draw_f1(file: &Path, title: &str, curves: &[(&str, Vec<(f64, f64)>)]) -> Result<()> {
    let root = BitMapBackend::new(file, F1_FIGURE_PX).into_drawing_area();
    root.fill(&WHITE).map_err(draw_err(file))?;
    let x_min = curves.iter().flat_map(|(_, c)| c.iter().map(|p| p.0)).fold(f64::INFINITY, f64::min).min(0.1);
    let x_max = curves.iter().flat_map(|(_, c)| c.iter().map(|p| p.0)).fold(f64::NEG_INFINITY, f64::max).max(1.0);
    let mut chart = ChartBuilder::on(&root)
        .caption(title, (FONT, 22))
        .margin(16)
        .x_label_area_size(48)
        .y_label_area_size(60)
        .build_cartesian_2d(x_min..x_max, 0.0..100.0)
        .map_err(draw_err(file))?;
    chart
        .configure_mesh()
        .x_desc("threshold")
        .y_desc("macro F1 (%), mean over folds")
        .label_style((FONT, 16))
        .axis_desc_style((FONT, 17))
        .draw()
        .map_err(draw_err(file))?;
    for (i, (model, curve)) in curves.iter().enumerate() {
        let color = Palette99::pick(i).to_rgba();
        chart
            .draw_series(LineSeries::new(curve.iter().map(|&(t, f1)| (t, 100.0 * f1)), color.stroke_width(3)))
            .map_err(draw_err(file))?
            .label(*model)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], color.stroke_width(3)));
        // The best point of each curve: where a test-fold pick would land.
        if let Some(&(t, f1)) = curve.iter().max_by(|a, b| a.1.total_cmp(&b.1)) {
            chart.draw_series([Circle::new((t, 100.0 * f1), 5, color.filled())]).map_err(draw_err(file))?;
        }
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerLeft)
        .label_font((FONT, 16))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(draw_err(file))?;
    root.present().map_err(draw_err(file))?;
    Ok(())
}

fn draw_confusion(file: &Path, title: &str, m: &ConfusionMatrix) -> Result<()> {
    let root = BitMapBackend::new(file, CONFUSION_FIGURE_PX).into_drawing_area();
    root.fill(&WHITE).map_err(draw_err(file))?;
    let (w, h) = CONFUSION_FIGURE_PX;
    let k = m.classes.len().max(1) as i32;
    let (left, top, right, bottom) = (130i32, 70i32, 20i32, 90i32);
    let cell = ((w as i32 - left - right).min(h as i32 - top - bottom) / k).max(1);
    let text = |size: u32| TextStyle::from((FONT, size).into_font()).color(&BLACK);
    root.draw(&Text::new(title.to_string(), (16, 16), text(20))).map_err(draw_err(file))?;
    // Colour by the share of each actual class (a column): the recall view,
    // readable whatever the class sizes; the cell shows the count.
    let col_totals: Vec<u64> =
        (0..m.classes.len()).map(|a| m.counts.iter().map(|row| row.get(a).copied().unwrap_or(0)).sum()).collect();
    for (p, row) in m.counts.iter().enumerate() {
        for (a, &n) in row.iter().enumerate() {
            let share = if col_totals[a] > 0 { n as f64 / col_totals[a] as f64 } else { 0.0 };
            let shade = (255.0 - 200.0 * share).round().clamp(0.0, 255.0) as u8;
            let fill = RGBColor(shade, shade, 255);
            let (x0, y0) = (left + a as i32 * cell, top + p as i32 * cell);
            root.draw(&Rectangle::new([(x0, y0), (x0 + cell, y0 + cell)], fill.filled())).map_err(draw_err(file))?;
            root.draw(&Rectangle::new([(x0, y0), (x0 + cell, y0 + cell)], BLACK.stroke_width(1))).map_err(draw_err(file))?;
            let ink = if share > 0.6 { WHITE } else { BLACK };
            let style = TextStyle::from((FONT, 18).into_font()).color(&ink);
            root.draw(&Text::new(n.to_string(), (x0 + cell / 2 - 10, y0 + cell / 2 - 9), style)).map_err(draw_err(file))?;
        }
    }
    for (i, c) in m.classes.iter().enumerate() {
        let i = i as i32;
        root.draw(&Text::new(c.name().to_string(), (left + i * cell + 4, top + k * cell + 8), text(14)))
            .map_err(draw_err(file))?;
        root.draw(&Text::new(c.name().to_string(), (12, top + i * cell + cell / 2 - 7), text(14)))
            .map_err(draw_err(file))?;
    }
    root.draw(&Text::new("actual", (left + k * cell / 2 - 20, top + k * cell + 34), text(16))).map_err(draw_err(file))?;
    root.draw(&Text::new("predicted (rows)", (12, top - 24), text(16))).map_err(draw_err(file))?;
    root.present().map_err(draw_err(file))?;
    Ok(())
}

/// The figures section of paper.md: each figure linked by its file name,
/// relative to paper.md (both are in the output directory).
pub fn markdown(figures: &[Figure]) -> String {
    if figures.is_empty() {
        return String::new();
    }
    let mut md = String::from("\n## Figures\n\n");
    for kind in [FigureKind::F1Threshold, FigureKind::Confusion] {
        let heading = match kind {
            FigureKind::F1Threshold => "Macro F1 against the threshold (mean test curve over folds; a dot marks each curve's best):",
            FigureKind::Confusion => "Confusion matrices at the picked threshold, summed over folds (rows predicted, columns actual):",
        };
        let of_kind: Vec<&Figure> = figures.iter().filter(|f| f.kind == kind).collect();
        if of_kind.is_empty() {
            continue;
        }
        md.push_str(heading);
        md.push_str("\n\n");
        for f in of_kind {
            let name = f.file.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            md.push_str(&format!("![{}]({name})\n\n", f.title));
        }
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Text reaches the pixels through the embedded font alone: a bitmap
    /// with only a string drawn on it has dark pixels where the string is.
    #[test]
    fn text_renders_from_the_embedded_font() {
        register_font().expect("font");
        let (w, h) = (200u32, 60u32);
        let mut buf = vec![255u8; (w * h * 3) as usize];
        {
            let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
            root.draw(&Text::new("F1 0.85", (10, 10), (FONT, 30).into_font().color(&BLACK))).expect("draw");
            root.present().expect("present");
        }
        let dark = buf.chunks(3).filter(|p| p.iter().all(|&c| c < 100)).count();
        assert!(dark > 100, "only {dark} dark pixels: the text did not render");
    }

    #[test]
    fn slugs_are_file_safe() {
        assert_eq!(slug("f-rnn-el+"), "f-rnn-el-plus");
        assert_eq!(slug("all_new_features"), "all_new_features");
        assert_eq!(slug("a/b c"), "a_b_c");
    }
}
