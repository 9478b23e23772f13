//! Convolutions and spatial soft-argmax for vision policies (MIL), in the differentiable ops:
//! im2col is a [`Gather`], so its backward is a scatter (col2im) and col2im's is im2col again, and
//! a convolution is im2col followed by one GEMM. Images are NHWC rows: one image per row, its
//! columns `(h · W + w) · C + c`.

use std::sync::{Arc, Mutex};

use crate::ops::Gather;
use crate::var::Var;
use crate::Float;

/// A cached im2col index: the geometry and image count it is for.
type Im2colEntry = ((Conv2d, usize), Arc<Gather>);

/// A 2-D convolution's geometry: input H × W × C, a KH × KW kernel, stride, zero padding.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Conv2d {
    pub height: usize,
    pub width: usize,
    pub channels: usize,
    pub kernel: (usize, usize),
    pub stride: usize,
    pub padding: usize,
}

impl Conv2d {
    /// The output's height and width.
    pub fn out_hw(&self) -> (usize, usize) {
        let o = |n: usize, k: usize| (n + 2 * self.padding - k) / self.stride + 1;
        (o(self.height, self.kernel.0), o(self.width, self.kernel.1))
    }

    /// Columns of im2col's output: one per kernel tap and input channel, `(kh · KW + kw) · C + c`.
    pub fn patch(&self) -> usize {
        self.kernel.0 * self.kernel.1 * self.channels
    }

    /// im2col of `images` images (cached: a policy convolves the same shapes at every step).
    pub fn im2col(&self, images: usize) -> Arc<Gather> {
        static CACHE: Mutex<Vec<Im2colEntry>> = Mutex::new(Vec::new());
        let key = (*self, images);
        let mut cache = CACHE.lock().expect("im2col cache");
        if let Some((_, g)) = cache.iter().find(|(k, _)| *k == key) {
            return g.clone();
        }
        let g = self.build_im2col(images);
        if cache.len() >= 32 {
            cache.remove(0);
        }
        cache.push((key, g.clone()));
        g
    }

    /// Output row `(n · OH + oh) · OW + ow` holds that position's patch.
    fn build_im2col(&self, images: usize) -> Arc<Gather> {
        let (oh, ow) = self.out_hw();
        let (h, w, c) = (self.height, self.width, self.channels);
        let (kh, kw) = self.kernel;
        let mut src = Vec::with_capacity(images * oh * ow * self.patch());
        for n in 0..images {
            for y in 0..oh {
                for x in 0..ow {
                    for i in 0..kh {
                        for j in 0..kw {
                            let (yy, xx) = ((y * self.stride + i) as isize, (x * self.stride + j) as isize);
                            let (yy, xx) = (yy - self.padding as isize, xx - self.padding as isize);
                            let inside = yy >= 0 && xx >= 0 && (yy as usize) < h && (xx as usize) < w;
                            for ch in 0..c {
                                src.push(if inside {
                                    (n * h * w * c + (yy as usize * w + xx as usize) * c + ch) as u32
                                } else {
                                    Gather::ZERO
                                });
                            }
                        }
                    }
                }
            }
        }
        Gather::new(src, (images, h * w * c), (images * oh * ow, self.patch()))
    }

    /// `images` (N × H·W·C) convolved with `weights` (KH·KW·C × OC) plus `bias` (1 × OC):
    /// N × OH·OW·OC, NHWC again.
    pub fn forward<T: Float>(&self, images: &Var<T>, weights: &Var<T>, bias: &Var<T>) -> Var<T> {
        let n = images.shape().0;
        assert_eq!(
            images.shape().1,
            self.height * self.width * self.channels,
            "conv2d: image size"
        );
        assert_eq!(weights.shape().0, self.patch(), "conv2d: kernel size");
        let (oh, ow) = self.out_hw();
        let oc = weights.shape().1;
        images
            .gather(&self.im2col(n))
            .matmul(weights)
            .add(bias)
            .reshape((n, oh * ow * oc))
    }
}

/// Spatial soft-argmax (Levine et al. 2016): per channel of NHWC `images` (N × H·W·C), a softmax
/// over the H·W positions and the expected position under it, x and y in [−1, 1]: N × 2C, the
/// columns `2c` (x) and `2c + 1` (y).
pub fn spatial_soft_argmax<T: Float>(images: &Var<T>, height: usize, width: usize, channels: usize) -> Var<T> {
    let n = images.shape().0;
    let hw = height * width;
    assert_eq!(images.shape().1, hw * channels, "spatial soft-argmax: image size");
    // Rows (n, c), columns the positions.
    let mut src = Vec::with_capacity(n * hw * channels);
    for i in 0..n {
        for c in 0..channels {
            for p in 0..hw {
                src.push((i * hw * channels + p * channels + c) as u32);
            }
        }
    }
    let maps = images.gather(&Gather::new(src, images.shape(), (n * channels, hw)));
    // The row maximum as a constant: the softmax is unchanged, exp cannot overflow.
    let max: Vec<T> = maps
        .value()
        .data()
        .chunks(hw)
        .map(|r| r.iter().copied().fold(T::neg_infinity(), T::max))
        .collect();
    let e = maps
        .sub(&Var::constant(crate::Tensor::from_vec(max, (n * channels, 1))))
        .exp();
    let softmax = e.div(&e.sum_axis(crate::Axis::Cols));
    let coord = |k: usize, len: usize| {
        if len == 1 {
            T::zero()
        } else {
            T::c(2.0 * k as f64 / (len - 1) as f64 - 1.0)
        }
    };
    let grid = crate::Tensor::from_fn((hw, 2), |p, xy| {
        if xy == 0 {
            coord(p % width, width)
        } else {
            coord(p / width, height)
        }
    });
    softmax.matmul(&Var::constant(grid)).reshape((n, 2 * channels))
}
