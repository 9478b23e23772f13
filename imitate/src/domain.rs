//! Reaching tasks: a task is a scene's three colours and which of them to reach. Colours come from
//! a fixed palette split into meta-training and held-out colours; a test task's target colour is
//! held out. A state-based policy sees the targets in palette order — the same slot for the same
//! task in every trial, a different slot across tasks — so the slot is what a demonstration tells.

use envs::reach::{Layout, TARGETS};
use rand::rngs::StdRng;
use rand::seq::index::sample;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

/// Palette size: hues spaced evenly around the colour wheel at two saturation levels.
pub const PALETTE: usize = 48;

/// Which colours a split's targets are drawn from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    /// Meta-training: three colours out of every four in the palette.
    Train,
    /// Meta-test: every fourth colour, never a training task's target.
    Test,
}

impl Split {
    fn holds(self, color: usize) -> bool {
        (color % 4 == 3) == (self == Split::Test)
    }
}

/// The colour of palette entry `i` (RGB in [0, 1]).
pub fn color(i: usize) -> [f32; 3] {
    let hue = (i % (PALETTE / 2)) as f32 / (PALETTE / 2) as f32;
    let saturation = if i < PALETTE / 2 { 0.9 } else { 0.5 };
    envs::render::hsv(hue, saturation, 0.9)
}

/// One reaching task.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Task {
    /// The scene's palette colours, ascending (the order the policy sees the targets in).
    pub colors: [usize; TARGETS],
    /// Which of them is the target.
    pub goal: usize,
}

impl Task {
    /// A task of `split`: a target colour of the split, two distractor colours of any split.
    pub fn sample(rng: &mut impl Rng, split: Split) -> Self {
        let targets: Vec<usize> = (0..PALETTE).filter(|&c| split.holds(c)).collect();
        let target = targets[rng.random_range(0..targets.len())];
        let others: Vec<usize> = (0..PALETTE).filter(|&c| c != target).collect();
        let picked = sample(rng, others.len(), TARGETS - 1);
        let mut colors = [target; TARGETS];
        for (slot, i) in picked.iter().enumerate() {
            colors[slot + 1] = others[i];
        }
        colors.sort_unstable();
        let goal = colors
            .iter()
            .position(|&c| c == target)
            .expect("target among the colours");
        Self { colors, goal }
    }

    /// `count` tasks of a split from one seed (the same seed gives the same list; a shorter list
    /// is a prefix of a longer one, so dataset sizes nest).
    pub fn list(split: Split, seed: u64, count: usize) -> Vec<Self> {
        let mut rng = StdRng::seed_from_u64(seed);
        (0..count).map(|_| Self::sample(&mut rng, split)).collect()
    }

    /// The target colour's palette index.
    pub fn target_color(&self) -> usize {
        self.colors[self.goal]
    }

    /// A trial's scene: the task's colours at fresh positions.
    pub fn layout(&self, rng: &mut impl Rng) -> Layout {
        Layout::sample(rng, self.colors.map(color))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn test_targets_are_never_training_targets() {
        let train: Vec<_> = Task::list(Split::Train, 1, 500)
            .iter()
            .map(Task::target_color)
            .collect();
        let test: Vec<_> = Task::list(Split::Test, 2, 500).iter().map(Task::target_color).collect();
        assert!(train.iter().all(|c| !test.contains(c)));
        let slots: Vec<usize> = Task::list(Split::Train, 1, 300).iter().map(|t| t.goal).collect();
        for s in 0..TARGETS {
            let n = slots.iter().filter(|&&g| g == s).count();
            assert!(n > 60, "slot {s} is the goal in {n} of 300 tasks");
        }
        assert_eq!(Task::list(Split::Train, 1, 10), Task::list(Split::Train, 1, 20)[..10]);
    }
}
