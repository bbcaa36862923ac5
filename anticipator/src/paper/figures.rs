//! The paper's own figures (Tables I-III of Jain et al., ICCV 2015), one
//! table for the deep models and the baselines, printed beside ours.

/// What the paper reports for one (setting, model) row.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PublishedFigures {
    /// Macro precision, percent.
    pub pr_pct: f64,
    /// Macro recall, percent.
    pub re_pct: f64,
    /// Time-to-maneuver, seconds (0 where the paper has none: chance).
    pub ttm_s: f64,
    /// False positive predictions, percent; `None` where the paper has none.
    pub fpp_pct: Option<f64>,
}

impl PublishedFigures {
    /// The F1 of the paper's macro precision and recall, percent (the
    /// paper prints no F1 of its own).
    pub fn f1_pct(&self) -> f64 {
        2.0 * self.pr_pct * self.re_pct / (self.pr_pct + self.re_pct)
    }
}

const fn row(pr_pct: f64, re_pct: f64, ttm_s: f64, fpp_pct: Option<f64>) -> PublishedFigures {
    PublishedFigures { pr_pct, re_pct, ttm_s, fpp_pct }
}

/// `(setting, model, figures)`, in the paper's table order.
const TABLE: &[(&str, &str, PublishedFigures)] = &[
    ("lane", "s-rnn", row(85.4, 86.0, 3.53, Some(16.2))),
    ("lane", "f-rnn-ul", row(92.7, 84.4, 3.46, Some(19.2))),
    ("lane", "f-rnn-el", row(88.2, 86.0, 3.42, Some(10.8))),
    ("turns", "s-rnn", row(75.2, 75.3, 3.68, Some(16.7))),
    ("turns", "f-rnn-ul", row(81.2, 78.6, 3.94, Some(25.0))),
    ("turns", "f-rnn-el", row(83.8, 79.9, 3.78, Some(23.3))),
    ("all", "s-rnn", row(78.0, 71.1, 3.15, Some(19.2))),
    ("all", "f-rnn-ul", row(82.2, 75.9, 3.75, Some(21.5))),
    ("all", "f-rnn-el", row(84.5, 77.1, 3.58, Some(27.7))),
    ("all_new_features", "f-rnn-el", row(90.5, 87.4, 3.16, None)),
    ("lane", "chance", row(33.3, 33.3, 0.0, None)),
    ("turns", "chance", row(33.3, 33.3, 0.0, None)),
    ("all", "chance", row(20.0, 20.0, 0.0, None)),
    ("lane", "svm", row(73.7, 57.8, 2.40, Some(15.3))),
    ("turns", "svm", row(64.7, 47.2, 2.40, Some(13.3))),
    ("all", "svm", row(43.7, 37.7, 1.20, Some(24.0))),
    ("lane", "random-forest", row(71.2, 53.4, 3.00, Some(16.2))),
    ("turns", "random-forest", row(68.6, 44.4, 1.20, Some(12.9))),
    ("all", "random-forest", row(51.9, 27.7, 1.20, Some(17.5))),
    ("lane", "hmm-e", row(75.0, 60.4, 3.46, Some(36.2))),
    ("turns", "hmm-e", row(74.4, 66.6, 4.04, Some(33.3))),
    ("all", "hmm-e", row(63.9, 60.2, 3.26, Some(63.8))),
    ("lane", "hmm-f", row(76.4, 75.2, 3.62, Some(23.1))),
    ("turns", "hmm-f", row(75.6, 60.1, 3.58, Some(23.3))),
    ("all", "hmm-f", row(64.2, 36.8, 2.61, Some(11.5))),
    ("lane", "hmm-e+f", row(80.9, 79.6, 3.61, Some(30.0))),
    ("turns", "hmm-e+f", row(73.5, 75.3, 4.53, Some(21.2))),
    ("all", "hmm-e+f", row(67.8, 67.7, 3.72, Some(40.7))),
    ("lane", "iohmm", row(81.6, 79.6, 3.98, Some(28.4))),
    ("turns", "iohmm", row(77.6, 75.9, 4.42, Some(25.0))),
    ("all", "iohmm", row(74.2, 71.2, 3.83, Some(40.0))),
    ("lane", "aio-hmm", row(83.8, 79.2, 3.80, Some(24.6))),
    ("turns", "aio-hmm", row(80.8, 75.2, 4.16, Some(20.0))),
    ("all", "aio-hmm", row(77.4, 71.2, 3.53, Some(30.7))),
];

/// The paper's figures for a row; `None` where the paper has no such row.
pub fn published_figures(setting: &str, model: &str) -> Option<PublishedFigures> {
    TABLE.iter().find(|(s, m, _)| *s == setting && *m == model).map(|(_, _, f)| *f)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_row_is_listed_once() {
        for (i, (s, m, _)) in TABLE.iter().enumerate() {
            assert!(TABLE[..i].iter().all(|(s2, m2, _)| (s2, m2) != (s, m)), "{s} {m} listed twice");
        }
        assert_eq!(published_figures("lane", "f-rnn-el").map(|f| f.fpp_pct), Some(Some(10.8)));
        assert_eq!(published_figures("all_new_features", "svm"), None);
    }
}
