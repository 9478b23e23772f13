//! Omniglot's folder layout (github.com/brendenlake/omniglot): `images_background/` and
//! `images_evaluation/`, each `ALPHABET/characterNN/*.png` with 105 × 105 images of black ink
//! on white. [`load`] reads it into a [`Dataset`] at the benchmark's size (area-averaged), so a
//! user with the real data runs the same commands; [`write`] writes a dataset in that layout
//! (the tests' fixture, made from generated glyphs).

use crate::dataset::{Class, Dataset, Split};
use std::fs::{self, File};
use std::io::{BufReader, BufWriter};
use std::path::{Path, PathBuf};

/// What went wrong reading or writing the layout, naming the path.
#[derive(Debug, thiserror::Error)]
pub enum OmniglotError {
    #[error("{path}: {message}")]
    Layout { path: PathBuf, message: String },
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: not a readable PNG: {source}")]
    Png {
        path: PathBuf,
        #[source]
        source: png::DecodingError,
    },
    #[error("{path}: cannot write the PNG: {source}")]
    Encode {
        path: PathBuf,
        #[source]
        source: png::EncodingError,
    },
}

const SPLITS: [&str; 2] = ["images_background", "images_evaluation"];

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> OmniglotError + '_ {
    move |source| OmniglotError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// The entries of `dir` that are folders (`dirs`) or PNG files, sorted by name.
fn entries(dir: &Path, dirs: bool) -> Result<Vec<PathBuf>, OmniglotError> {
    let mut out = Vec::new();
    for entry in fs::read_dir(dir).map_err(io(dir))? {
        let path = entry.map_err(io(dir))?.path();
        let png = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("png"));
        if (dirs && path.is_dir()) || (!dirs && png) {
            out.push(path);
        }
    }
    out.sort();
    Ok(out)
}

fn name(path: &Path) -> String {
    path.file_name().unwrap_or_default().to_string_lossy().into_owned()
}

/// Reads Omniglot's layout under `root` at `size` × `size`.
pub fn load(root: &Path, size: usize) -> Result<Dataset, OmniglotError> {
    let mut splits = SPLITS.iter().map(|split| {
        let dir = root.join(split);
        if !dir.is_dir() {
            return Err(OmniglotError::Layout {
                path: dir,
                message: "no such folder (Omniglot's layout has images_background/ and images_evaluation/)".into(),
            });
        }
        let mut out = Split::new(size);
        for alphabet in entries(&dir, true)? {
            for character in entries(&alphabet, true)? {
                let files = entries(&character, false)?;
                if files.is_empty() {
                    return Err(OmniglotError::Layout {
                        path: character,
                        message: "a character folder without PNG images".into(),
                    });
                }
                let images = files.iter().map(|f| read_ink(f, size)).collect::<Result<_, _>>()?;
                let class = Class {
                    alphabet: name(&alphabet),
                    name: name(&character),
                };
                out.push(class, images);
            }
        }
        if out.is_empty() {
            return Err(OmniglotError::Layout {
                path: dir,
                message: "no ALPHABET/CHARACTER/*.png under it".into(),
            });
        }
        Ok(out)
    });
    let background = splits.next().expect("two splits")?;
    let evaluation = splits.next().expect("two splits")?;
    Ok(Dataset { background, evaluation })
}

/// One image's ink (255 − luminance), area-averaged to `size` × `size`.
fn read_ink(path: &Path, size: usize) -> Result<Vec<u8>, OmniglotError> {
    let png_error = |source| OmniglotError::Png {
        path: path.to_path_buf(),
        source,
    };
    let file = File::open(path).map_err(io(path))?;
    let mut decoder = png::Decoder::new(BufReader::new(file));
    decoder.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut reader = decoder.read_info().map_err(png_error)?;
    let mut buf = vec![0; reader.output_buffer_size().unwrap_or(0)];
    let info = reader.next_frame(&mut buf).map_err(png_error)?;
    let (w, h) = (info.width as usize, info.height as usize);
    let channels = info.color_type.samples();
    let ink: Vec<f64> = (0..w * h)
        .map(|p| {
            let px = &buf[p * channels..(p + 1) * channels];
            let colour = if channels >= 3 { &px[..3] } else { &px[..1] };
            255.0 - colour.iter().map(|&c| f64::from(c)).sum::<f64>() / colour.len() as f64
        })
        .collect();
    Ok(resample(&ink, w, h, size))
}

/// Area averaging of a `w` × `h` image to `size` × `size`: each output pixel is the mean of the
/// source area it covers, fractional pixels weighted by their overlap.
fn resample(image: &[f64], w: usize, h: usize, size: usize) -> Vec<u8> {
    // weights[o][i]: how much of source pixel i falls into output pixel o (along one axis).
    let weights = |n: usize| -> Vec<Vec<(usize, f64)>> {
        let scale = n as f64 / size as f64;
        (0..size)
            .map(|o| {
                let (lo, hi) = (o as f64 * scale, (o + 1) as f64 * scale);
                (lo.floor() as usize..(hi.ceil() as usize).min(n))
                    .map(|i| (i, (hi.min(i as f64 + 1.0) - lo.max(i as f64)) / scale))
                    .filter(|&(_, wt)| wt > 0.0)
                    .collect()
            })
            .collect()
    };
    let (wx, wy) = (weights(w), weights(h));
    let mut out = Vec::with_capacity(size * size);
    for row in &wy {
        for col in &wx {
            let v: f64 = row
                .iter()
                .flat_map(|&(y, a)| col.iter().map(move |&(x, b)| a * b * image[y * w + x]))
                .sum();
            out.push(v.round().clamp(0.0, 255.0) as u8);
        }
    }
    out
}

/// Writes `dataset` in Omniglot's layout under `root` (black ink on white, 8-bit grey).
pub fn write(dataset: &Dataset, root: &Path) -> Result<(), OmniglotError> {
    for (split, data) in SPLITS.iter().zip([&dataset.background, &dataset.evaluation]) {
        for (c, class) in data.classes.iter().enumerate() {
            let dir = root.join(split).join(&class.alphabet).join(&class.name);
            fs::create_dir_all(&dir).map_err(io(&dir))?;
            for i in 0..data.count(c) {
                let path = dir.join(format!("{:04}_{:02}.png", c + 1, i + 1));
                let file = File::create(&path).map_err(io(&path))?;
                let encode_error = |source| OmniglotError::Encode {
                    path: path.clone(),
                    source,
                };
                let mut encoder = png::Encoder::new(BufWriter::new(file), data.size as u32, data.size as u32);
                encoder.set_color(png::ColorType::Grayscale);
                encoder.set_depth(png::BitDepth::Eight);
                let paper: Vec<u8> = data.image(c, i).iter().map(|&ink| 255 - ink).collect();
                let mut writer = encoder.write_header().map_err(encode_error)?;
                writer.write_image_data(&paper).map_err(encode_error)?;
                writer.finish().map_err(encode_error)?;
            }
        }
    }
    Ok(())
}
