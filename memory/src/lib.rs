//! Memory for meta-learning (issue 51), on Limber's autodiff core and knowing nothing of control
//! or imitation: the key-value memory of "Learning to Remember Rare Events" (Kaiser et al. 2017,
//! [`lrre`]) and the attention of "Matching Networks for One Shot Learning" (Vinyals et al.
//! 2016, [`matching`]).

pub mod lrre;
pub mod matching;

#[cfg(test)]
mod tests;
