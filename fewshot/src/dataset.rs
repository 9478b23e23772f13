//! Character classes and their images, and the N-way K-shot episodes drawn from them.

use dynamics::Tensor;
use rand::seq::index::sample;
use rand::Rng;

/// A character: its alphabet and name (Omniglot's folder names).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Class {
    pub alphabet: String,
    pub name: String,
}

/// Classes with their images, `size` × `size` ink in 0..=255 (0 = blank paper).
#[derive(Clone, Debug)]
pub struct Split {
    pub size: usize,
    pub classes: Vec<Class>,
    pixels: Vec<u8>,
    /// Per class, its first image and its image count.
    ranges: Vec<(usize, usize)>,
}

/// Lake et al.'s split: background classes to train on, evaluation classes to test on.
#[derive(Clone, Debug)]
pub struct Dataset {
    pub background: Split,
    pub evaluation: Split,
}

impl Split {
    pub fn new(size: usize) -> Self {
        Self {
            size,
            classes: Vec::new(),
            pixels: Vec::new(),
            ranges: Vec::new(),
        }
    }

    /// Adds a class with its images (each `size`²).
    pub fn push(&mut self, class: Class, images: Vec<Vec<u8>>) {
        let first = self.pixels.len() / (self.size * self.size);
        for image in &images {
            assert_eq!(image.len(), self.size * self.size, "an image of the wrong size");
            self.pixels.extend_from_slice(image);
        }
        self.classes.push(class);
        self.ranges.push((first, images.len()));
    }

    pub fn len(&self) -> usize {
        self.classes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.classes.is_empty()
    }

    /// Images of `class`.
    pub fn count(&self, class: usize) -> usize {
        self.ranges[class].1
    }

    /// The `i`th image of `class`.
    pub fn image(&self, class: usize, i: usize) -> &[u8] {
        let (first, count) = self.ranges[class];
        assert!(i < count, "image {i} of a class with {count}");
        let n = self.size * self.size;
        &self.pixels[(first + i) * n..(first + i + 1) * n]
    }

    /// Each class and its rotations by 90°, 180° and 270° as three new classes (the few-shot
    /// papers' augmentation of Omniglot's background set).
    pub fn with_rotations(&self) -> Split {
        let mut out = Split::new(self.size);
        let s = self.size;
        for (c, class) in self.classes.iter().enumerate() {
            for quarter in 0..4 {
                let images = (0..self.count(c))
                    .map(|i| {
                        let mut image = self.image(c, i).to_vec();
                        for _ in 0..quarter {
                            image = (0..s * s).map(|p| image[(s - 1 - p % s) * s + p / s]).collect();
                        }
                        image
                    })
                    .collect();
                let name = match quarter {
                    0 => class.name.clone(),
                    q => format!("{}/rot{}", class.name, 90 * q),
                };
                out.push(
                    Class {
                        alphabet: class.alphabet.clone(),
                        name,
                    },
                    images,
                );
            }
        }
        out
    }

    /// The images of `items` ((class, image) pairs) as rows of ink in [0, 1].
    pub fn rows(&self, items: &[(usize, usize)]) -> Tensor<f64> {
        let n = self.size * self.size;
        let mut data = Vec::with_capacity(items.len() * n);
        for &(c, i) in items {
            data.extend(self.image(c, i).iter().map(|&p| f64::from(p) / 255.0));
        }
        Tensor::from_vec(data, (items.len(), n))
    }
}

/// An N-way K-shot episode: `ways` classes of a split, relabelled 0..ways in a random order;
/// `shots` support images and `queries` query images of each, all distinct.
#[derive(Clone, Debug)]
pub struct Episode {
    pub ways: usize,
    pub support: Vec<(usize, usize)>,
    pub support_labels: Vec<usize>,
    pub query: Vec<(usize, usize)>,
    pub query_labels: Vec<usize>,
}

impl Episode {
    pub fn sample(split: &Split, ways: usize, shots: usize, queries: usize, rng: &mut impl Rng) -> Self {
        assert!(ways <= split.len(), "{ways}-way episodes from {} classes", split.len());
        let mut e = Episode {
            ways,
            support: Vec::new(),
            support_labels: Vec::new(),
            query: Vec::new(),
            query_labels: Vec::new(),
        };
        for (label, class) in sample(rng, split.len(), ways).into_iter().enumerate() {
            let count = split.count(class);
            assert!(
                shots + queries <= count,
                "{shots} shots and {queries} queries from a class of {count} images"
            );
            let picks = sample(rng, count, shots + queries).into_vec();
            for (k, &i) in picks.iter().enumerate() {
                let (items, labels) = if k < shots {
                    (&mut e.support, &mut e.support_labels)
                } else {
                    (&mut e.query, &mut e.query_labels)
                };
                items.push((class, i));
                labels.push(label);
            }
        }
        e
    }
}
