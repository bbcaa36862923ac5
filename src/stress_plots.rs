//! The stress sweep's PNG plots: per knob, four panels (precision, recall,
//! time to maneuver, fpp) against the knob's value, each point with its
//! confidence interval as an error bar.
//!
//! Text is drawn by plotters' ab_glyph backend from the DejaVu font the
//! `dejavu` crate embeds, so plotting needs no system font and renders the
//! same everywhere.

use std::path::Path;
use std::sync::Once;

use anyhow::{anyhow, Result};
use plotters::prelude::*;
use plotters::style::FontStyle;

use crate::stress::report::SweepReport;
use crate::stress::stats::Metric;

const FONT: &str = "sans-serif";

fn register_font() -> Result<()> {
    static ONCE: Once = Once::new();
    let mut result = Ok(());
    ONCE.call_once(|| {
        result = plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular())
            .map_err(|_| anyhow!("the embedded DejaVu Sans font could not be read"));
    });
    result
}

const PANELS: [(Metric, &str); 4] =
    [(Metric::Pr, "precision"), (Metric::Re, "recall"), (Metric::TtmS, "time to maneuver (s)"), (Metric::Fpp, "fpp")];

/// Writes `path` (PNG, 1200 x 900).
pub fn plot_sweep(sweep: &SweepReport, path: &Path) -> Result<()> {
    register_font()?;
    let err = |e: &dyn std::fmt::Display| anyhow!("plotting {}: {e}", path.display());
    let root = BitMapBackend::new(path, (1200, 900)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let title = format!("{} ({}): 95% bootstrap intervals", sweep.knob, sweep.unit);
    let root = root.titled(&title, (FONT, 26)).map_err(|e| err(&e))?;
    let xs: Vec<f64> = sweep.points.iter().map(|p| p.value).collect();
    let (mut x0, mut x1) = (xs.iter().copied().fold(f64::INFINITY, f64::min), xs.iter().copied().fold(f64::NEG_INFINITY, f64::max));
    if !(x0.is_finite() && x1.is_finite()) {
        return Err(anyhow!("sweep {} has no points to plot", sweep.knob));
    }
    // A margin of a tenth of the span (or 0.5 for one point) keeps the end
    // error bars off the axes.
    let pad = if x1 > x0 { 0.1 * (x1 - x0) } else { 0.5 };
    x0 -= pad;
    x1 += pad;
    for (area, (metric, label)) in root.split_evenly((2, 2)).iter().zip(PANELS) {
        let curve = sweep.curve(metric);
        let y1 = match metric {
            Metric::TtmS => curve.iter().map(|(_, e)| e.hi).fold(1.0_f64, f64::max) * 1.1,
            _ => 1.0,
        };
        let mut chart = ChartBuilder::on(area)
            .caption(label, (FONT, 20))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(x0..x1, 0.0..y1)
            .map_err(|e| err(&e))?;
        chart
            .configure_mesh()
            .x_desc(format!("{} ({})", sweep.knob, sweep.unit))
            .label_style((FONT, 14))
            .draw()
            .map_err(|e| err(&e))?;
        let color = RGBColor(31, 119, 180);
        chart.draw_series(LineSeries::new(curve.iter().map(|(x, e)| (*x, e.value)), color.stroke_width(2))).map_err(|e| err(&e))?;
        chart.draw_series(curve.iter().map(|(x, e)| Circle::new((*x, e.value), 4, color.filled()))).map_err(|e| err(&e))?;
        let cap = 0.01 * (x1 - x0);
        for (x, e) in &curve {
            let bar = [
                vec![(*x, e.lo), (*x, e.hi)],
                vec![(*x - cap, e.lo), (*x + cap, e.lo)],
                vec![(*x - cap, e.hi), (*x + cap, e.hi)],
            ];
            chart.draw_series(bar.into_iter().map(|pts| PathElement::new(pts, color))).map_err(|e| err(&e))?;
        }
    }
    root.present().map_err(|e| err(&e))?;
    Ok(())
}
