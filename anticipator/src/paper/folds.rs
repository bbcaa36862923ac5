//! The folds a row of the paper is evaluated on: the published folds
//! (`<data>/folds/<setting>/fold_<k>`), read by one loader that checks them
//! against their setting, and drive-grouped folds of our own features.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::FoldData;
use crate::import::fold_pickle::{fold_dirs, read_fold, FoldError, FoldSplit};
use crate::episode::Maneuver;
use crate::rng::SplitMix64;
use crate::setting::Setting;
use crate::splits::{Assignment, Split, SplitError, SplitEvent, SPLIT_FORMAT_VERSION};
use crate::train::data::{augmented_with_origin, event_of, Event};

#[derive(Debug, thiserror::Error)]
pub enum FoldsError {
    #[error(transparent)]
    Read(#[from] FoldError),
    /// A fold that is not of the setting it was read for.
    #[error("{}: {problem}", dir.display())]
    NotOfSetting { dir: PathBuf, problem: String },
    #[error("no folds for {setting} under {}", dir.display())]
    NoFolds { setting: Setting, dir: PathBuf },
}

/// Checks that a fold split's `actions` are the setting's classes in order,
/// so its label numbers map to the setting's outputs.
pub fn check_actions(split: &FoldSplit, setting: Setting) -> Result<(), String> {
    let want: Vec<&str> = setting.classes().iter().map(|m| m.name()).collect();
    if split.actions.iter().map(String::as_str).ne(want.iter().copied()) {
        return Err(format!("fold actions {:?} are not the {setting} classes {want:?}", split.actions));
    }
    Ok(())
}

/// The test events of a fold split: one unpadded sequence each.
pub fn events_from_split(split: &FoldSplit, setting: Setting) -> Result<Vec<Event>, String> {
    check_actions(split, setting)?;
    split.sequences.iter().enumerate().map(|(i, s)| event_of(s, setting).ok_or_else(|| format!("test sequence {i} has no labelled step"))).collect()
}

/// One published fold directory as fold number `fold` (1-based) of
/// `setting`: both halves' classes must be the setting's and the training
/// features of the setting's dimension.
pub fn read_published_fold(dir: &Path, setting: Setting, fold: usize) -> Result<FoldData, FoldsError> {
    let read = read_fold(dir)?;
    let not_of_setting = |problem: String| FoldsError::NotOfSetting { dir: dir.to_path_buf(), problem };
    let dims = setting.feature_layout().dims();
    if read.train.feature_dim() != Some(dims) {
        return Err(not_of_setting(format!(
            "features of {:?} dimensions, the {setting} setting takes {dims}",
            read.train.feature_dim()
        )));
    }
    check_actions(&read.train, setting).map_err(not_of_setting)?;
    let test = events_from_split(&read.test, setting).map_err(not_of_setting)?;
    Ok(FoldData { fold, train: read.train.sequences, test, train_drives: None })
}

/// The first `max_folds` published folds of a setting under `data_root`
/// (the folder holding `folds/`), numbered from 1.
pub fn published_folds(data_root: &Path, setting: Setting, max_folds: usize) -> Result<Vec<FoldData>, FoldsError> {
    let setting_dir = data_root.join("folds").join(setting.name());
    let dirs = fold_dirs(&setting_dir)?;
    if dirs.is_empty() {
        return Err(FoldsError::NoFolds { setting, dir: setting_dir });
    }
    dirs.iter().take(max_folds).enumerate().map(|(i, dir)| read_published_fold(dir, setting, i + 1)).collect()
}

/// The drive-grouped folds of [`crate::splits`] for one setting, from our
/// extractor's features: test events are whole event sequences; training
/// sequences are each event plus its prefixes of at least
/// `MIN_PREFIX_WINDOWS` windows (the reference's augmentation keeps the
/// first window too), with the maneuver classes repeated to about the
/// end_action count (the reference balances classes the same way).
/// Events of classes outside the setting are left out. Unless the split is
/// [`random_event_split`]'s, each training sequence's drive goes along, so
/// the validation events are carved by drive too.
pub fn grouped_folds(
    episodes: &[crate::Episode],
    setting: Setting,
    split: &crate::splits::Split,
) -> Vec<FoldData> {
    let layout = setting.feature_layout();
    let classes = setting.classes();
    let fold_of: BTreeMap<&str, usize> =
        split.assignments.iter().map(|a| (a.event.event.as_str(), a.fold)).collect();
    let by_drive = split.grouping != RANDOM_GROUPING;
    // (fold, class output index, features, drive) per usable event.
    let mut events: Vec<(usize, u8, Vec<Vec<f32>>, &str)> = Vec::new();
    for ep in episodes {
        let Some(k) = classes.iter().position(|&c| c == ep.maneuver) else { continue };
        let Some(&fold) = fold_of.get(ep.id.as_str()) else { continue };
        let feats = crate::features::extract_f32(ep, layout);
        if !feats.is_empty() {
            events.push((fold, (k + 1) as u8, feats, crate::episode::drive_id_of(&ep.id)));
        }
    }
    (0..split.folds)
        .map(|fold| {
            let mut train_events: Vec<(u8, &[Vec<f32>])> = Vec::new();
            let mut train_event_drives: Vec<&str> = Vec::new();
            let mut test = Vec::new();
            for (f, label, feats, drive) in &events {
                if *f == fold {
                    test.push(Event { features: feats.clone(), actual: classes[usize::from(*label) - 1] });
                } else {
                    train_events.push((*label, feats));
                    train_event_drives.push(drive);
                }
            }
            let (origins, train): (Vec<usize>, Vec<_>) = augmented_with_origin(&train_events).into_iter().unzip();
            let train_drives = by_drive.then(|| origins.iter().map(|&o| train_event_drives[o].to_string()).collect());
            FoldData { fold: fold + 1, train, test, train_drives }
        })
        .collect()
}

/// A random event-level split, stratified by class: each class's events
/// shuffled (seeded) and dealt round the folds, drives ignored. The later
/// Brain4Cars works split this way; events of one drive land on both
/// sides, so its scores leak the drive and sit above the drive-grouped
/// ones. Only for comparison with them.
pub fn random_event_split(events: &[SplitEvent], folds: usize, seed: u64) -> Result<Split, SplitError> {
    if folds < 2 {
        return Err(SplitError::TooFewFolds(folds));
    }
    if events.len() < folds {
        return Err(SplitError::TooFewDrives { folds, drives: events.len() });
    }
    let mut seen = std::collections::BTreeSet::new();
    if let Some(e) = events.iter().find(|e| !seen.insert(e.event.as_str())) {
        return Err(SplitError::DuplicateEvent(e.event.clone()));
    }
    let mut rng = SplitMix64::new(seed ^ 0x0e7e_4717_5b11);
    let mut assignments = Vec::with_capacity(events.len());
    // Dealing continues across classes so the fold sizes stay within one.
    let mut next = 0usize;
    for class in Maneuver::ALL {
        let mut mine: Vec<&SplitEvent> = events.iter().filter(|e| e.maneuver == class).collect();
        rng.shuffle(&mut mine);
        for e in mine {
            assignments.push(Assignment { event: e.clone(), fold: next % folds });
            next += 1;
        }
    }
    Ok(Split { format_version: SPLIT_FORMAT_VERSION, folds, grouping: RANDOM_GROUPING.into(), assignments })
}

/// The `grouping` of [`random_event_split`]'s splits.
pub const RANDOM_GROUPING: &str = "event (random; drives leak across folds)";

#[cfg(test)]
mod tests {
    use super::*;
    use crate::episode::Maneuver;
    use crate::train::data::LabelledSequence;

    fn split(actions: &[&str], sequences: Vec<LabelledSequence>) -> FoldSplit {
        FoldSplit { sequences, actions: actions.iter().map(|a| a.to_string()).collect() }
    }

    #[test]
    fn random_split_is_stratified_seeded_and_mixes_drives() {
        let events: Vec<SplitEvent> = (0..50)
            .map(|i| SplitEvent::new(&format!("2014_d{}_{i}_0", i % 5), if i % 5 == 0 { Maneuver::LTurn } else { Maneuver::EndAction }))
            .collect();
        let s = random_event_split(&events, 5, 7).unwrap();
        assert_eq!(s, random_event_split(&events, 5, 7).unwrap(), "same seed, same split");
        assert_ne!(s, random_event_split(&events, 5, 8).unwrap());
        for f in 0..5 {
            let mine: Vec<&Assignment> = s.assignments.iter().filter(|a| a.fold == f).collect();
            assert_eq!(mine.len(), 10);
            assert_eq!(mine.iter().filter(|a| a.event.maneuver == Maneuver::LTurn).count(), 2, "fold {f}");
        }
        let drive_folds = |d: &str| s.assignments.iter().filter(|a| a.event.drive == d).map(|a| a.fold).collect::<std::collections::BTreeSet<_>>();
        assert!(drive_folds("2014_d1").len() > 1, "a drive is spread over folds");
        assert!(random_event_split(&events[..3], 5, 1).is_err());
        assert!(random_event_split(&events, 1, 1).is_err());
    }

    fn episode(id: &str, maneuver: Maneuver) -> crate::Episode {
        crate::Episode {
            id: id.into(),
            source: crate::Source::Synthetic { scenario: "t".into(), seed: 0 },
            maneuver,
            frame_rate_hz: 25.0,
            first_tracked_frame: 0,
            maneuver_start_frame: 150,
            inside: vec![crate::InsideFrame::default(); 151],
            outside: vec![crate::OutsideFrame::default(); 151],
        }
    }

    #[test]
    fn drive_grouped_folds_name_each_training_sequences_drive_and_random_ones_do_not() {
        let classes = [Maneuver::EndAction, Maneuver::LChange, Maneuver::RChange];
        let eps: Vec<crate::Episode> = (0..12).map(|i| episode(&format!("2014_d{}_{i}_150", i / 2), classes[i % 3])).collect();
        let events: Vec<SplitEvent> = eps.iter().map(|e| SplitEvent::new(&e.id, e.maneuver)).collect();
        let by_drive = crate::splits::grouped_stratified_split(&events, 3).unwrap();
        let folds = grouped_folds(&eps, Setting::Lane, &by_drive);
        assert_eq!(folds.len(), 3);
        for f in &folds {
            let drives = f.train_drives.as_ref().expect("drive-grouped folds carry drives");
            assert_eq!(drives.len(), f.train.len());
            assert!(!f.train.is_empty() && !f.test.is_empty());
            let test_drives: std::collections::BTreeSet<&str> =
                by_drive.assignments.iter().filter(|a| a.fold + 1 == f.fold).map(|a| a.event.drive.as_str()).collect();
            assert!(drives.iter().all(|d| !test_drives.contains(d.as_str())), "fold {}: a test drive trains", f.fold);
        }
        let random = random_event_split(&events, 3, 1).unwrap();
        assert!(grouped_folds(&eps, Setting::Lane, &random).iter().all(|f| f.train_drives.is_none()));
    }

    #[test]
    fn actions_must_be_the_setting_classes_in_order() {
        assert_eq!(check_actions(&split(&["end_action", "lchange", "rchange"], vec![]), Setting::Lane), Ok(()));
        let err = check_actions(&split(&["end_action", "rchange", "lchange"], vec![]), Setting::Lane).unwrap_err();
        assert!(err.contains("are not the lane classes"), "{err}");
        assert!(check_actions(&split(&["end_action", "lturn", "rturn"], vec![]), Setting::Lane).is_err());
    }

    #[test]
    fn test_events_drop_padding_and_name_their_class() {
        let padded = LabelledSequence { features: vec![vec![0.0], vec![1.0], vec![2.0]], labels: vec![0, 3, 3] };
        let events = events_from_split(&split(&["end_action", "lturn", "rturn"], vec![padded]), Setting::Turns).unwrap();
        assert_eq!(events, [Event { features: vec![vec![1.0], vec![2.0]], actual: Maneuver::RTurn }]);
        let only_padding = LabelledSequence { features: vec![vec![0.0]], labels: vec![0] };
        let err = events_from_split(&split(&["end_action", "lturn", "rturn"], vec![only_padding]), Setting::Turns).unwrap_err();
        assert_eq!(err, "test sequence 0 has no labelled step");
    }
}
