//! A few-shot classification benchmark (issue 51) on Limber's autodiff core and its memory
//! modules, knowing nothing of control or imitation: procedurally generated glyphs as
//! Omniglot's stand-in ([`glyphs`]), a loader for Omniglot's real folder layout ([`omniglot`]),
//! N-way K-shot episodes ([`dataset`]), and four methods scored on the same episodes
//! ([`methods`], [`bench`]): raw-pixel nearest neighbour, matching networks, the LRRE memory and
//! MAML.

pub mod bench;
pub mod dataset;
pub mod glyphs;
pub mod methods;
pub mod net;
pub mod omniglot;

pub use bench::{preset, run, BenchConfig, Method, Row};
pub use dataset::{Dataset, Episode, Split};
pub use glyphs::GlyphSpec;

#[cfg(test)]
mod tests;
