//! The paper's figures: a small real `b4c paper` run (published `lane`
//! folds, F-RNN-EL, 3 epochs, 2 folds) draws one F1-threshold figure per
//! protocol and one confusion matrix per row, as PNG files that decode, at
//! the documented sizes, with the model's line and the matrix's cells on
//! them; paper.md links every one; `--plots-from` redraws the same pixels
//! from paper.json alone, and bad inputs fail with a message.

mod common;

use std::path::Path;

use common::{require, run, stderr};

/// Width, height and RGBA pixels of a PNG.
fn decode(path: &Path) -> (u32, u32, Vec<[u8; 4]>) {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut decoder = png::Decoder::new(std::io::BufReader::new(file));
    decoder.set_transformations(png::Transformations::EXPAND | png::Transformations::ALPHA);
    let mut reader = decoder.read_info().unwrap_or_else(|e| panic!("{} is not a PNG: {e}", path.display()));
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(info.bit_depth, png::BitDepth::Eight);
    let px = buf[..info.buffer_size()].chunks(4).map(|c| [c[0], c[1], c[2], c[3]]).collect();
    (info.width, info.height, px)
}

#[test]
fn paper_draws_f1_threshold_and_confusion_figures() {
    let Some(data) = require::real_data() else { return };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("paper");
    let o = run(&[
        "paper", "--data", data.to_str().unwrap(), "--out", out.to_str().unwrap(), "--models", "f-rnn-el",
        "--settings", "lane", "--epochs", "3", "--max-folds", "2", "--no-grouped", "--no-baselines",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let md = std::fs::read_to_string(out.join("paper.md")).unwrap();
    let mut images = Vec::new();
    for protocol in ["reference", "validation"] {
        let f1 = format!("f1_threshold_published_lane_{protocol}.png");
        let cm = format!("confusion_published_lane_{protocol}_f-rnn-el.png");
        let (w, h, px) = decode(&out.join(&f1));
        assert_eq!((w, h), (900, 560), "{f1}");
        // The model's curve is drawn in the first palette colour
        // (Palette99 0: rgb 230 25 75).
        let line = px.iter().filter(|p| p[0] == 230 && p[1] == 25 && p[2] == 75).count();
        assert!(line > 300, "{f1}: {line} pixels of the model's line");
        // Text (title, ticks, legend) puts dark pixels on the white page.
        let dark = px.iter().filter(|p| p[0] < 80 && p[1] < 80 && p[2] < 80).count();
        assert!(dark > 2000, "{f1}: only {dark} dark pixels, no text or axes");
        let (w, h, px) = decode(&out.join(&cm));
        assert_eq!((w, h), (640, 600), "{cm}");
        // Cells are shaded blue by their column's share: several shades.
        let shades: std::collections::BTreeSet<[u8; 4]> =
            px.iter().filter(|p| p[2] == 255 && p[0] == p[1] && p[0] < 255).copied().collect();
        assert!(shades.len() >= 2, "{cm}: cell shades {shades:?}");
        for name in [&f1, &cm] {
            assert!(md.contains(&format!("]({name})")), "paper.md does not link {name}:\n{md}");
        }
        images.push(f1);
        images.push(cm);
    }

    // --plots-from: the same pixels again, from paper.json alone.
    let before: Vec<Vec<u8>> = images.iter().map(|n| std::fs::read(out.join(n)).unwrap()).collect();
    for n in &images {
        std::fs::remove_file(out.join(n)).unwrap();
    }
    std::fs::remove_file(out.join("paper.md")).unwrap();
    let o = run(&["paper", "--plots-from", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    for (n, b) in images.iter().zip(&before) {
        assert_eq!(&std::fs::read(out.join(n)).unwrap(), b, "{n} redrawn differently");
    }
    assert_eq!(std::fs::read_to_string(out.join("paper.md")).unwrap(), md);

    // Bad inputs: no paper.json, and one that is not a paper.
    let empty = dir.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let o = run(&["paper", "--plots-from", empty.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("paper.json"), "{}", stderr(&o));
    std::fs::write(empty.join("paper.json"), r#"{"rows": [{"model": 3}]}"#).unwrap();
    let o = run(&["paper", "--plots-from", empty.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("rows") && !stderr(&o).contains("panicked"), "{}", stderr(&o));
}
