//! The class sets of the published folds (`folds/<setting>/`): which
//! maneuvers a model tells apart, in output order.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::episode::Maneuver;
use crate::features::FeatureLayout;

/// The class sets of the published folds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Setting {
    /// end_action, lchange, rchange.
    Lane,
    /// end_action, lturn, rturn.
    Turns,
    /// All five classes (Table I features).
    All,
    /// All five classes, head-pose features (Table III).
    AllNewFeatures,
    /// All five classes, head pose plus the raw-track motion features
    /// (ours, beyond the paper: drive-grouped folds only).
    AllMotion,
    /// The lane classes on the head-pose features of `all_new_features`
    /// (ours: drive-grouped folds only; the paper's lane folds have the
    /// face features alone).
    LaneNewFeatures,
    /// The lane classes on the features of `all_motion` (ours, likewise).
    LaneMotion,
    /// The turn classes on the features of `all_motion` (ours, likewise).
    TurnsMotion,
}

const LANE_CLASSES: [Maneuver; 3] = [Maneuver::EndAction, Maneuver::LChange, Maneuver::RChange];
const TURN_CLASSES: [Maneuver; 3] = [Maneuver::EndAction, Maneuver::LTurn, Maneuver::RTurn];

impl Setting {
    /// The feature layout of the setting's published folds.
    pub fn feature_layout(self) -> FeatureLayout {
        match self {
            Setting::AllNewFeatures | Setting::LaneNewFeatures => FeatureLayout::HeadPose16,
            Setting::AllMotion | Setting::LaneMotion | Setting::TurnsMotion => FeatureLayout::Motion24,
            Setting::All | Setting::Lane | Setting::Turns => FeatureLayout::Face13,
        }
    }

    pub const ALL: [Setting; 8] = [
        Setting::Lane,
        Setting::Turns,
        Setting::All,
        Setting::AllNewFeatures,
        Setting::AllMotion,
        Setting::LaneNewFeatures,
        Setting::LaneMotion,
        Setting::TurnsMotion,
    ];

    /// The name of the setting's folder under `folds/`.
    pub fn name(self) -> &'static str {
        match self {
            Setting::Lane => "lane",
            Setting::Turns => "turns",
            Setting::All => "all",
            Setting::AllNewFeatures => "all_new_features",
            Setting::AllMotion => "all_motion",
            Setting::LaneNewFeatures => "lane_new_features",
            Setting::LaneMotion => "lane_motion",
            Setting::TurnsMotion => "turns_motion",
        }
    }

    /// Whether the paper's data has folds of this setting (`folds/<name>/`);
    /// ours (`all_motion`, `lane_new_features`, `lane_motion`,
    /// `turns_motion`) exist only
    /// as drive-grouped folds of our features.
    pub const fn has_published_folds(self) -> bool {
        matches!(self, Setting::Lane | Setting::Turns | Setting::All | Setting::AllNewFeatures)
    }

    /// The classes in output order (output `i + 1` is `classes()[i]`).
    pub const fn classes(self) -> &'static [Maneuver] {
        match self {
            Setting::Lane | Setting::LaneNewFeatures | Setting::LaneMotion => &LANE_CLASSES,
            Setting::Turns | Setting::TurnsMotion => &TURN_CLASSES,
            Setting::All | Setting::AllNewFeatures | Setting::AllMotion => &Maneuver::ALL,
        }
    }

    /// Outputs of a model for this setting: the padding label plus the classes.
    pub fn output_count(self) -> usize {
        self.classes().len() + 1
    }
}

impl fmt::Display for Setting {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A setting name that is none of `lane`, `turns`, `all`, `all_new_features`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown setting {0:?}: expected lane, turns, all, all_new_features, all_motion, lane_new_features, lane_motion or turns_motion")]
pub struct UnknownSetting(pub String);

impl FromStr for Setting {
    type Err = UnknownSetting;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Setting::ALL
            .into_iter()
            .find(|setting| setting.name() == s)
            .ok_or_else(|| UnknownSetting(s.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use Maneuver::{EndAction, LChange, LTurn, RChange};

    #[test]
    fn settings_parse_display_and_classes() {
        for s in Setting::ALL {
            assert_eq!(s.name().parse::<Setting>(), Ok(s));
            assert_eq!(s.to_string(), s.name());
            assert_eq!(
                serde_json::to_string(&s).unwrap(),
                format!("\"{}\"", s.name())
            );
            assert_eq!(s.classes()[0], EndAction);
            assert_eq!(s.output_count(), s.classes().len() + 1);
        }
        assert_eq!(Setting::Lane.classes(), &[EndAction, LChange, RChange]);
        assert_eq!(
            Setting::Turns.classes(),
            &[EndAction, LTurn, Maneuver::RTurn]
        );
        assert_eq!(Setting::AllNewFeatures.classes(), Setting::All.classes());
        assert_eq!(Setting::LaneMotion.classes(), Setting::Lane.classes());
        assert!(Setting::AllNewFeatures.has_published_folds() && !Setting::LaneMotion.has_published_folds() && !Setting::AllMotion.has_published_folds());
        assert_eq!(Setting::LaneNewFeatures.feature_layout(), Setting::AllNewFeatures.feature_layout());
        assert_eq!(Setting::All.classes(), &Maneuver::ALL);
        assert_eq!(
            "uturn".parse::<Setting>(),
            Err(UnknownSetting("uturn".into()))
        );
    }
}
