//! The real events of one drive-grouped fold: the split of
//! [`crate::splits::grouped_stratified_split`] over the real events with at
//! least one window, as `b4c split` and `b4c paper` make it, so that a
//! driver population fitted on the other folds can be measured against
//! drives it never saw.

use std::collections::BTreeSet;

use serde::Serialize;

use super::RealismError;
use crate::features::episode_windows;
use crate::splits::{grouped_stratified_split, SplitEvent};
use crate::Episode;

/// Which fold was kept and how much of the real data that is.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct RealFold {
    /// 1-based, as `b4c split` prints it; the split file's `fold` is this
    /// minus one.
    pub fold: usize,
    pub folds: usize,
    pub events: usize,
    pub drives: usize,
}

/// The event and drive ids of fold `fold` (1-based) of `folds`, over the
/// episodes with a window: what [`real_fold`] keeps, and what a fit on
/// the other folds (`b4c calibrate --holdout-fold`) leaves out.
pub fn fold_members(real: &[Episode], folds: usize, fold: usize) -> Result<(BTreeSet<String>, BTreeSet<String>), RealismError> {
    if fold == 0 || fold > folds {
        return Err(RealismError::NoSuchFold { fold, folds });
    }
    let usable: Vec<SplitEvent> =
        real.iter().filter(|ep| !episode_windows(ep).is_empty()).map(|ep| SplitEvent::new(&ep.id, ep.maneuver)).collect();
    let split = grouped_stratified_split(&usable, folds)?;
    let (test, _) = split.partition(fold - 1);
    Ok((test.iter().map(|e| e.event.clone()).collect(), test.iter().map(|e| e.drive.clone()).collect()))
}

/// The episodes of fold `fold` (1-based) of `folds`; episodes without a
/// window are in no fold and are dropped.
pub fn real_fold(real: Vec<Episode>, folds: usize, fold: usize) -> Result<(Vec<Episode>, RealFold), RealismError> {
    let (keep, drives) = fold_members(&real, folds, fold)?;
    let info = RealFold { fold, folds, events: keep.len(), drives: drives.len() };
    let kept: Vec<Episode> = real.into_iter().filter(|ep| keep.contains(ep.id.as_str())).collect();
    Ok((kept, info))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Maneuver, Source};

    /// A real-like event of drive `drive`; `windows` false: too short for one.
    fn event(drive: usize, i: usize, windows: bool) -> Episode {
        Episode {
            id: format!("2014{drive:04}_1200{drive:02}_{i}_{}", i + 1),
            source: Source::Synthetic { scenario: "t".into(), seed: 0 },
            maneuver: Maneuver::ALL[(drive + i) % 5],
            frame_rate_hz: 25.0,
            first_tracked_frame: 0,
            maneuver_start_frame: if windows { 150 } else { 10 },
            inside: Vec::new(),
            outside: Vec::new(),
        }
    }

    #[test]
    fn a_fold_is_whole_drives_and_the_folds_cover_every_usable_event_once() {
        let all: Vec<Episode> = (0..12).flat_map(|d| (0..1 + d % 4).map(move |i| event(d, i, true))).chain([event(99, 0, false)]).collect();
        let usable = all.len() - 1;
        let mut seen = std::collections::BTreeMap::new();
        for k in 1..=4 {
            let (kept, info) = real_fold(all.clone(), 4, k).unwrap();
            assert_eq!((info.fold, info.folds, info.events), (k, 4, kept.len()));
            assert!(!kept.is_empty() && kept.iter().all(|e| e.drive_id() != "20140099_120099"));
            for e in &kept {
                assert!(seen.insert(e.id.clone(), e.drive_id().to_string()).is_none(), "{} in two folds", e.id);
            }
            // Whole drives: every event of a kept drive is kept.
            let drives: std::collections::BTreeSet<&str> = kept.iter().map(|e| e.drive_id()).collect();
            assert_eq!(drives.len(), info.drives);
            assert_eq!(all.iter().filter(|e| drives.contains(e.drive_id())).count(), kept.len());
        }
        assert_eq!(seen.len(), usable);
        // The same fold as the split module's 0-based fold k - 1.
        let events: Vec<SplitEvent> = all[..usable].iter().map(|e| SplitEvent::new(&e.id, e.maneuver)).collect();
        let split = grouped_stratified_split(&events, 4).unwrap();
        let (test, _) = split.partition(1);
        let (kept, _) = real_fold(all.clone(), 4, 2).unwrap();
        assert_eq!(kept.iter().map(|e| e.id.as_str()).collect::<Vec<_>>(), test.iter().map(|e| e.event.as_str()).collect::<Vec<_>>());
    }

    #[test]
    fn fold_numbers_outside_one_to_n_are_errors() {
        let all: Vec<Episode> = (0..6).map(|d| event(d, 0, true)).collect();
        assert!(matches!(real_fold(all.clone(), 5, 0), Err(RealismError::NoSuchFold { fold: 0, folds: 5 })));
        assert!(matches!(real_fold(all.clone(), 5, 6), Err(RealismError::NoSuchFold { fold: 6, folds: 5 })));
        assert!(matches!(real_fold(all, 7, 1), Err(RealismError::Split(_))));
    }
}
