use super::*;
use crate::causality::{require_causal, verify_causal};

/// Row `t` leans to output `1 + (t + shift) % 3` and, with `lookahead`,
/// declares that it reads that many later windows.
struct Leaning {
    name: &'static str,
    setting: Setting,
    shift: usize,
    lookahead: usize,
}

impl SequenceModel for Leaning {
    fn name(&self) -> &str {
        self.name
    }
    fn setting(&self) -> Setting {
        self.setting
    }
    fn lookahead_windows(&self) -> usize {
        self.lookahead
    }
    fn zero_state(&self) -> StepState {
        StepState::new((0usize, Vec::<f32>::new()))
    }
    fn step<'s>(&self, state: &'s mut StepState, window: &[f32]) -> Result<&'s [f32], StepError> {
        let (t, row): &mut (usize, Vec<f32>) = state.get_mut(self.name)?;
        *row = vec![0.1; self.setting.output_count()];
        row[1 + (*t + self.shift) % 3] = 0.7 - 0.1 * window[0].clamp(0.0, 1.0);
        row[0] = 1.0 - row[1..].iter().sum::<f32>();
        *t += 1;
        Ok(row)
    }
}

fn leaning(name: &'static str, shift: usize) -> Box<dyn SequenceModel> {
    Box::new(Leaning { name, setting: Setting::Lane, shift, lookahead: 0 })
}

fn windows(n: usize) -> Vec<Vec<f32>> {
    let dims = Setting::Lane.feature_layout().dims();
    (0..n).map(|t| vec![t as f32 * 0.2; dims]).collect()
}

#[test]
fn rows_are_the_weighted_average_of_the_members_and_sum_to_one() {
    let b = Blend::new("blend", vec![(3.0, leaning("a", 0)), (1.0, leaning("b", 1))]).unwrap();
    assert_eq!(b.weights(), [("a", 0.75), ("b", 0.25)]);
    let xs = windows(5);
    let rows = b.sequence(&xs).unwrap();
    let a = leaning("a", 0).sequence(&xs).unwrap();
    let c = leaning("b", 1).sequence(&xs).unwrap();
    for t in 0..5 {
        for k in 0..4 {
            assert!((rows[t][k] - (0.75 * a[t][k] + 0.25 * c[t][k])).abs() < 1e-6, "t {t} k {k}");
        }
        assert!((rows[t].iter().sum::<f32>() - 1.0).abs() < 1e-5);
    }
}

#[test]
fn batch_rows_are_the_online_rows_bit_for_bit_and_causal() {
    let b = Blend::new("blend", vec![(0.4, leaning("a", 0)), (0.6, leaning("b", 2))]).unwrap();
    let xs = windows(7);
    let batch = b.sequence(&xs).unwrap();
    let mut state = b.zero_state();
    for (t, w) in xs.iter().enumerate() {
        let online = b.step(&mut state, w).unwrap();
        assert!(online.iter().zip(&batch[t]).all(|(x, y)| x.to_bits() == y.to_bits()), "step {t}");
    }
    verify_causal(&b, &xs).unwrap();
}

#[test]
fn a_member_that_reads_ahead_makes_the_blend_refused_online() {
    let ahead = Box::new(Leaning { name: "smoother", setting: Setting::Lane, shift: 0, lookahead: 2 });
    let b = Blend::new("blend", vec![(0.5, leaning("a", 0)), (0.5, ahead)]).unwrap();
    assert_eq!(b.lookahead_windows(), 2);
    let err = require_causal(&b).unwrap_err();
    assert!(err.to_string().contains("not causal"), "{err}");
}

#[test]
fn members_of_another_setting_or_bad_weights_are_refused() {
    let turns = Box::new(Leaning { name: "t", setting: Setting::Turns, shift: 0, lookahead: 0 });
    let err = Blend::new("blend", vec![(0.5, leaning("a", 0)), (0.5, turns)]).err().unwrap();
    assert!(matches!(err, BlendError::Mismatch { index: 1, .. }), "{err}");
    assert_eq!(Blend::new("blend", vec![]).err(), Some(BlendError::NoMembers));
    assert!(matches!(Blend::new("blend", vec![(0.0, leaning("a", 0))]).err(), Some(BlendError::Weights(_))));
    assert!(matches!(Blend::new("blend", vec![(f32::NAN, leaning("a", 0))]).err(), Some(BlendError::Weights(_))));
}

#[test]
fn a_state_of_another_model_is_refused() {
    let b = Blend::new("blend", vec![(1.0, leaning("a", 0))]).unwrap();
    let mut foreign = leaning("a", 0).zero_state();
    assert!(matches!(b.step(&mut foreign, &windows(1)[0]), Err(StepError::ForeignState { .. })));
}

/// A [`Leaning`] that offers a copy of itself, as the trained models do.
#[derive(Clone)]
struct Keepable(&'static str, usize);

impl SequenceModel for Keepable {
    fn name(&self) -> &str {
        self.0
    }
    fn setting(&self) -> Setting {
        Setting::Lane
    }
    fn boxed_clone(&self) -> Option<Box<dyn SequenceModel>> {
        Some(Box::new(self.clone()))
    }
    fn zero_state(&self) -> StepState {
        Leaning { name: self.0, setting: Setting::Lane, shift: self.1, lookahead: 0 }.zero_state()
    }
    fn step<'s>(&self, state: &'s mut StepState, window: &[f32]) -> Result<&'s [f32], StepError> {
        Leaning { name: self.0, setting: Setting::Lane, shift: self.1, lookahead: 0 }.step(state, window)
    }
}

#[test]
fn a_blend_copies_itself_only_when_every_member_does() {
    let inner = Blend::new("inner", vec![(1.0, Box::new(Keepable("a", 0)) as Box<dyn SequenceModel>), (1.0, Box::new(Keepable("b", 1)))]).unwrap();
    let copy = inner.boxed_clone().expect("every member offers a copy");
    let xs = windows(6);
    assert_eq!(copy.sequence(&xs).unwrap(), inner.sequence(&xs).unwrap());
    // A blend of blends (a member averaging its best checkpoints) is kept the same way.
    let outer = Blend::new("outer", vec![(1.0, copy), (1.0, Box::new(Keepable("c", 2)))]).unwrap();
    assert_eq!(outer.boxed_clone().unwrap().sequence(&xs).unwrap(), outer.sequence(&xs).unwrap());
    let unkeepable = Blend::new("blend", vec![(1.0, Box::new(Keepable("a", 0)) as Box<dyn SequenceModel>), (1.0, leaning("b", 1))]).unwrap();
    assert!(unkeepable.boxed_clone().is_none());
}
