//! Procedural glyphs, Omniglot's stand-in: Omniglot's images cannot be had on this project's
//! machines (every package that ships it downloads them at run time), so a seeded generator
//! draws alphabets of stroke-drawn characters with Omniglot's sizes. An alphabet is a style —
//! a set of anchor points its strokes run between, a curvature, a stroke count and a few
//! radicals (short strokes its characters share, which makes characters of one alphabet alike,
//! as in real scripts); a character is one to four strokes of quadratic Bézier segments; each
//! of its renderings moves the control points (stroke noise), applies an affine jitter
//! (rotation, scale, shear, shift) and a pen width, and is rasterised with anti-aliased edges.

use crate::dataset::{Class, Dataset, Split};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

/// The sizes of a generated glyph set; the defaults are Omniglot's (Lake et al. 2015): 30
/// background alphabets with 964 characters, 20 evaluation alphabets with 659, 20 renderings
/// of each, 28 × 28 as the few-shot papers downsample them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GlyphSpec {
    pub seed: u64,
    pub background_alphabets: usize,
    pub background_characters: usize,
    pub evaluation_alphabets: usize,
    pub evaluation_characters: usize,
    pub renderings: usize,
    /// Images are `size` × `size`.
    pub size: usize,
}

impl Default for GlyphSpec {
    fn default() -> Self {
        Self {
            seed: 0,
            background_alphabets: 30,
            background_characters: 964,
            evaluation_alphabets: 20,
            evaluation_characters: 659,
            renderings: 20,
            size: 28,
        }
    }
}

type Point = [f64; 2];

/// A rendering's per-stroke shift and per-control-point noise (standard deviations, unit square).
const STROKE_SHIFT: f64 = 0.04;
const POINT_NOISE: f64 = 0.04;

/// One stroke: control points and, per segment between two of them, how far its Bézier
/// control point bends off the chord (a fraction of the chord's length, signed).
#[derive(Clone, Debug)]
struct Stroke {
    points: Vec<Point>,
    bends: Vec<f64>,
}

/// An alphabet's style.
struct Style {
    anchors: Vec<Point>,
    curvature: f64,
    max_strokes: usize,
    radicals: Vec<Stroke>,
}

/// A character: its strokes in the unit square (y down).
#[derive(Clone, Debug)]
pub struct Character {
    strokes: Vec<Stroke>,
}

/// A generator stream for `(tag, index)` of `seed`, independent of every other.
fn stream(seed: u64, tag: u64, index: usize) -> StdRng {
    let mix = seed
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(tag.wrapping_mul(0xC2B2_AE3D_27D4_EB4F))
        .wrapping_add(index as u64);
    StdRng::seed_from_u64(mix)
}

fn gaussian(rng: &mut StdRng, sigma: f64) -> f64 {
    // Box–Muller; 1 − u keeps the logarithm finite.
    let (u, v): (f64, f64) = (rng.random(), rng.random());
    sigma * (-2.0 * (1.0 - u).ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

impl Style {
    fn new(rng: &mut StdRng) -> Self {
        let anchors = (0..rng.random_range(6..=10))
            .map(|_| [rng.random_range(0.15..0.85), rng.random_range(0.15..0.85)])
            .collect::<Vec<_>>();
        let curvature = rng.random_range(0.0..0.6);
        let max_strokes = rng.random_range(2..=5);
        let mut style = Self {
            anchors,
            curvature,
            max_strokes,
            radicals: Vec::new(),
        };
        style.radicals = (0..rng.random_range(2..=4)).map(|_| style.path(rng, 2)).collect();
        style
    }

    /// A stroke through `2..=2 + extra` of the anchors (no anchor twice in a row), jittered.
    fn path(&self, rng: &mut StdRng, extra: usize) -> Stroke {
        let n = rng.random_range(2..=2 + extra);
        let mut points: Vec<Point> = Vec::with_capacity(n);
        while points.len() < n {
            let a = self.anchors[rng.random_range(0..self.anchors.len())];
            let p = [a[0] + gaussian(rng, 0.03), a[1] + gaussian(rng, 0.03)];
            if points.last().is_none_or(|q| (q[0] - p[0]).hypot(q[1] - p[1]) > 0.1) {
                points.push(p);
            }
        }
        let bends = (1..n)
            .map(|_| {
                let sign = if rng.random::<bool>() { 1.0 } else { -1.0 };
                sign * self.curvature * rng.random_range(0.3..1.0)
            })
            .collect();
        Stroke { points, bends }
    }

    fn character(&self, rng: &mut StdRng) -> Character {
        let strokes = (0..rng.random_range(1..=self.max_strokes))
            .map(|_| {
                if rng.random::<f64>() < 0.35 {
                    // A radical, shifted and shrunk a little around its first point.
                    let r = &self.radicals[rng.random_range(0..self.radicals.len())];
                    let (dx, dy) = (rng.random_range(-0.1..0.1), rng.random_range(-0.1..0.1));
                    let s = rng.random_range(0.8..1.0);
                    let o = r.points[0];
                    let points = r
                        .points
                        .iter()
                        .map(|p| [o[0] + s * (p[0] - o[0]) + dx, o[1] + s * (p[1] - o[1]) + dy])
                        .collect();
                    Stroke {
                        points,
                        bends: r.bends.clone(),
                    }
                } else {
                    self.path(rng, 2)
                }
            })
            .collect();
        let mut c = Character { strokes };
        c.fit();
        c
    }
}

impl Character {
    /// Scales and centres the control points into [0.12, 0.88]² (the aspect kept), as Omniglot's
    /// characters fill their frame.
    fn fit(&mut self) {
        let points = || self.strokes.iter().flat_map(|s| s.points.iter());
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for p in points() {
            for a in 0..2 {
                lo[a] = lo[a].min(p[a]);
                hi[a] = hi[a].max(p[a]);
            }
        }
        let scale = 0.76 / (hi[0] - lo[0]).max(hi[1] - lo[1]).max(0.2);
        let centre = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0];
        for stroke in &mut self.strokes {
            for p in &mut stroke.points {
                *p = [0.5 + scale * (p[0] - centre[0]), 0.5 + scale * (p[1] - centre[1])];
            }
        }
    }

    /// One rendering, `size` × `size` ink in 0..=255 (row-major, y down).
    pub fn render(&self, size: usize, rng: &mut StdRng) -> Vec<u8> {
        let angle = rng.random_range(-0.25..0.25);
        let (sx, sy) = (rng.random_range(0.8..1.15), rng.random_range(0.8..1.15));
        let shear = rng.random_range(-0.2..0.2);
        let (tx, ty) = (rng.random_range(-0.08..0.08), rng.random_range(-0.08..0.08));
        let (c, s) = (f64::cos(angle), f64::sin(angle));
        let affine = |p: Point| {
            let (x, y) = (p[0] - 0.5, p[1] - 0.5);
            let (x, y) = (sx * (x + shear * y), sy * y);
            [c * x - s * y + 0.5 + tx, s * x + c * y + 0.5 + ty]
        };
        let half_width = rng.random_range(0.018..0.03);
        let mut segments = Vec::new();
        for stroke in &self.strokes {
            // Where a hand puts the stroke, then each control point's own wobble.
            let (dx, dy) = (gaussian(rng, STROKE_SHIFT), gaussian(rng, STROKE_SHIFT));
            let points: Vec<Point> = stroke
                .points
                .iter()
                .map(|p| {
                    [
                        p[0] + dx + gaussian(rng, POINT_NOISE),
                        p[1] + dy + gaussian(rng, POINT_NOISE),
                    ]
                })
                .collect();
            let mut line = vec![affine(points[0])];
            for (pair, bend) in points.windows(2).zip(&stroke.bends) {
                let bend = bend * rng.random_range(0.7..1.3);
                let (a, b) = (pair[0], pair[1]);
                let (mx, my) = ((a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0);
                let control = [mx - bend * (b[1] - a[1]), my + bend * (b[0] - a[0])];
                for k in 1..=8 {
                    let t = k as f64 / 8.0;
                    let u = 1.0 - t;
                    let q = [
                        u * u * a[0] + 2.0 * u * t * control[0] + t * t * b[0],
                        u * u * a[1] + 2.0 * u * t * control[1] + t * t * b[1],
                    ];
                    line.push(affine(q));
                }
            }
            segments.extend(line.windows(2).map(|w| (w[0], w[1])));
        }
        rasterize(&segments, half_width, size)
    }
}

/// Ink of the segments drawn with a round pen of `half_width` (unit square), anti-aliased over
/// one pixel: each segment visits only the pixels of its bounding box.
fn rasterize(segments: &[(Point, Point)], half_width: f64, size: usize) -> Vec<u8> {
    let px = 1.0 / size as f64;
    let reach = half_width + px;
    let mut nearest = vec![f64::INFINITY; size * size];
    for &(a, b) in segments {
        let span = |lo: f64, hi: f64| {
            let from = ((lo - reach) / px).floor().max(0.0) as usize;
            let to = (((hi + reach) / px).ceil().max(0.0) as usize).min(size);
            from..to
        };
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let length2 = (dx * dx + dy * dy).max(1e-18);
        for y in span(a[1].min(b[1]), a[1].max(b[1])) {
            for x in span(a[0].min(b[0]), a[0].max(b[0])) {
                let (cx, cy) = ((x as f64 + 0.5) * px, (y as f64 + 0.5) * px);
                let t = (((cx - a[0]) * dx + (cy - a[1]) * dy) / length2).clamp(0.0, 1.0);
                let d = (cx - a[0] - t * dx).hypot(cy - a[1] - t * dy);
                let n = &mut nearest[y * size + x];
                *n = n.min(d);
            }
        }
    }
    nearest
        .iter()
        .map(|&d| ((half_width + 0.5 * px - d) / px).clamp(0.0, 1.0))
        .map(|ink| (ink * 255.0).round() as u8)
        .collect()
}

/// Characters per alphabet: `total` over `alphabets` as evenly as it divides.
fn counts(total: usize, alphabets: usize) -> impl Iterator<Item = usize> {
    (0..alphabets).map(move |a| total / alphabets + usize::from(a < total % alphabets))
}

/// The characters of a glyph set, alphabet by alphabet: background first, then evaluation.
/// `characters()[i]` is (split, alphabet index, character).
pub fn characters(spec: &GlyphSpec) -> Vec<(bool, usize, Character)> {
    let mut out = Vec::new();
    let splits = [
        (true, spec.background_alphabets, spec.background_characters),
        (false, spec.evaluation_alphabets, spec.evaluation_characters),
    ];
    let mut alphabet = 0;
    for (background, alphabets, total) in splits {
        for count in counts(total, alphabets) {
            let style = Style::new(&mut stream(spec.seed, 1, alphabet));
            let mut rng = stream(spec.seed, 2, alphabet);
            out.extend((0..count).map(|_| (background, alphabet, style.character(&mut rng))));
            alphabet += 1;
        }
    }
    out
}

/// The glyph set `spec` describes, rendered at `size` (the spec's own, or e.g. 105 to write
/// Omniglot-sized PNGs): the same characters and renderings whatever the size.
pub fn generate_at(spec: &GlyphSpec, size: usize) -> Dataset {
    use rayon::prelude::*;
    let characters = characters(spec);
    let images: Vec<Vec<Vec<u8>>> = characters
        .par_iter()
        .enumerate()
        .map(|(i, (_, _, c))| {
            let mut rng = stream(spec.seed, 3, i);
            (0..spec.renderings).map(|_| c.render(size, &mut rng)).collect()
        })
        .collect();
    let mut dataset = Dataset {
        background: Split::new(size),
        evaluation: Split::new(size),
    };
    let mut index = vec![0usize; spec.background_alphabets + spec.evaluation_alphabets];
    for ((background, alphabet, _), renderings) in characters.iter().zip(images) {
        let split = if *background {
            &mut dataset.background
        } else {
            &mut dataset.evaluation
        };
        index[*alphabet] += 1;
        split.push(
            Class {
                alphabet: format!("Alphabet_{:02}", alphabet + 1),
                name: format!("character{:02}", index[*alphabet]),
            },
            renderings,
        );
    }
    dataset
}

/// The glyph set `spec` describes, at its own size.
pub fn generate(spec: &GlyphSpec) -> Dataset {
    generate_at(spec, spec.size)
}
