//! Optimizers, normalizer, checkpoints and the tape-free inference path.

use dynamics::infer::{LstmBf16, LstmInference, LstmWeights, MlpBf16, MlpInference, MlpWeights};
use dynamics::kernels::amx;
use dynamics::optim::{clip_by_global_norm, clip_by_value, Adam};
use dynamics::{Checkpoint, CheckpointError, Lstm, Mlp, Normalizer, Params, Tensor, Var};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

fn random(rng: &mut StdRng, shape: (usize, usize)) -> Tensor<f32> {
    Tensor::from_fn(shape, |_, _| rng.random_range(-1.0..1.0))
}

#[test]
fn adam_matches_the_bias_corrected_update() {
    let mut params = Params::new(vec![("w".into(), Tensor::from_vec(vec![1.0f64, -2.0], (1, 2)))]);
    let mut adam = Adam::new(0.1);
    let grads = [[0.5, -4.0], [0.1, 1.0], [-0.3, 2.0]];
    let (mut m, mut v, mut w) = ([0.0f64; 2], [0.0f64; 2], [1.0f64, -2.0]);
    for (t, g) in grads.iter().enumerate() {
        adam.step(&mut params, &[Tensor::from_vec(g.to_vec(), (1, 2))]);
        for i in 0..2 {
            m[i] = 0.9 * m[i] + 0.1 * g[i];
            v[i] = 0.999 * v[i] + 0.001 * g[i] * g[i];
            let m_hat = m[i] / (1.0 - 0.9f64.powi(t as i32 + 1));
            let v_hat = v[i] / (1.0 - 0.999f64.powi(t as i32 + 1));
            w[i] -= 0.1 * m_hat / (v_hat.sqrt() + 1e-8);
        }
        for (got, want) in params.vars[0].value().data().iter().zip(&w) {
            assert!((got - want).abs() < 1e-12, "step {t}");
        }
    }
    // Bias correction: the first step moves each weight by about lr, whatever the gradient's size.
    let mut fresh = Params::new(vec![("w".into(), Tensor::from_vec(vec![0.0f64], (1, 1)))]);
    Adam::new(0.1).step(&mut fresh, &[Tensor::scalar(1e-3)]);
    assert!((fresh.vars[0].item() + 0.1).abs() < 1e-6);
}

#[test]
fn gradient_clipping_by_value_and_global_norm() {
    let mut g = vec![
        Tensor::from_vec(vec![3.0f64, -4.0], (1, 2)),
        Tensor::from_vec(vec![12.0], (1, 1)),
    ];
    let norm = clip_by_global_norm(&mut g, 6.5);
    assert_eq!(norm, 13.0);
    let after: f64 = g.iter().flat_map(|t| t.data()).map(|x| x * x).sum::<f64>().sqrt();
    assert!((after - 6.5).abs() < 1e-12);
    assert!(
        (g[0].data()[0] / g[0].data()[1] + 0.75).abs() < 1e-12,
        "direction is kept"
    );
    clip_by_value(&mut g, 1.0);
    assert!(g.iter().flat_map(|t| t.data()).all(|x| x.abs() <= 1.0));
    let mut small = vec![Tensor::from_vec(vec![0.1f64], (1, 1))];
    clip_by_global_norm(&mut small, 1.0);
    assert_eq!(small[0].item(), 0.1, "a gradient inside the norm is left alone");
}

#[test]
fn normalizer_standardizes_and_survives_constant_columns() {
    let rng = &mut StdRng::seed_from_u64(1);
    let data = Tensor::from_fn((500, 3), |_, c| {
        if c == 2 {
            4.0
        } else {
            rng.random_range(-3.0..7.0) * (c + 1) as f64
        }
    });
    let norm = Normalizer::fit(&data);
    let z = norm.normalize(&data);
    let again = Normalizer::fit(&z);
    for c in 0..2 {
        assert!(again.mean[c].abs() < 1e-9 && (again.std[c] - 1.0).abs() < 1e-9);
    }
    assert_eq!(norm.std[2], 1.0, "constant column gets std 1");
    assert!(z.all_finite());
    let back = norm.denormalize(&z);
    assert!(back.zip(&data, |a, b| a - b).max_abs() < 1e-9);
    let json = serde_json::to_string(&norm).unwrap();
    assert_eq!(serde_json::from_str::<Normalizer>(&json).unwrap(), norm);
}

#[test]
fn checkpoints_round_trip_and_name_what_does_not_match() {
    let dir = std::env::temp_dir().join(format!("limber-ckpt-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("model.safetensors");
    let mlp = Mlp::new(4, &[8, 8], 3);
    let params: Params<f32> = mlp.init(&mut StdRng::seed_from_u64(2));
    let norm = Normalizer::identity(4);
    Checkpoint::new(&params)
        .with_meta("architecture", &mlp)
        .with_meta("normalizer", &norm)
        .save(&path)
        .unwrap();

    let loaded = Checkpoint::<f32>::load(&path).unwrap();
    assert_eq!(loaded.meta::<Mlp>("architecture").unwrap(), mlp);
    assert_eq!(loaded.meta::<Normalizer>("normalizer").unwrap(), norm);
    assert_eq!(loaded.meta::<String>("format").unwrap(), "limber");
    let back = loaded.params(&mlp.param_shapes(), "").unwrap();
    assert_eq!(back.names, params.names);
    assert_eq!(back.values(), params.values());

    let wider = Mlp::new(4, &[16, 8], 3);
    let err = loaded.params(&wider.param_shapes(), "").unwrap_err();
    assert!(
        matches!(&err, CheckpointError::Shape { name, .. } if name == "layers.0.weight"),
        "{err}"
    );
    assert!(err.to_string().contains("layers.0.weight") && err.to_string().contains("model.safetensors"));
    let deeper = Mlp::new(4, &[8, 8, 8], 3);
    let err = loaded.params(&deeper.param_shapes(), "").unwrap_err();
    assert!(err.to_string().contains("layers.2.weight"), "{err}");
    let shallower = Mlp::new(4, &[8], 3);
    let err = loaded.params(&shallower.param_shapes(), "").unwrap_err();
    assert!(
        matches!(err, CheckpointError::Shape { .. } | CheckpointError::Unexpected { .. }),
        "{err}"
    );
    let err = Checkpoint::<f64>::load(&path).unwrap_err();
    assert!(matches!(err, CheckpointError::Dtype { .. }), "{err}");
    assert!(matches!(
        loaded.meta::<Lstm>("architecture").unwrap_err(),
        CheckpointError::Metadata { .. }
    ));

    std::fs::write(dir.join("junk.safetensors"), b"not a checkpoint").unwrap();
    let err = Checkpoint::<f32>::load(dir.join("junk.safetensors")).unwrap_err();
    assert!(err.to_string().contains("junk.safetensors"), "{err}");
    // Python-readable: the header is plain safetensors JSON with our metadata.
    let bytes = std::fs::read(&path).unwrap();
    let header_len = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + header_len]).unwrap();
    assert_eq!(header["layers.0.weight"]["shape"], serde_json::json!([4, 8]));
    assert_eq!(header["__metadata__"]["format"], "\"limber\"");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_flipped_bit_anywhere_is_named_and_a_file_without_checksums_is_refused() {
    let dir = std::env::temp_dir().join(format!("limber-ckpt-bits-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("model.safetensors");
    let mlp = Mlp::new(4, &[8, 8], 3);
    let params: Params<f32> = mlp.init(&mut StdRng::seed_from_u64(2));
    Checkpoint::new(&params)
        .with_meta("architecture", &mlp)
        .save(&path)
        .unwrap();
    let good = std::fs::read(&path).unwrap();
    let header_len = u64::from_le_bytes(good[..8].try_into().unwrap()) as usize;
    let header: serde_json::Value = serde_json::from_slice(&good[8..8 + header_len]).unwrap();
    // One bit in each tensor's bytes, and one in a metadata value's digits.
    let mut names: Vec<(String, usize)> = header
        .as_object()
        .unwrap()
        .iter()
        .filter(|(k, _)| *k != "__metadata__")
        .map(|(k, v)| (k.clone(), v["data_offsets"][0].as_u64().unwrap() as usize))
        .collect();
    names.sort();
    for (name, offset) in &names {
        let mut bad = good.clone();
        bad[8 + header_len + offset + 1] ^= 0x04;
        std::fs::write(&path, &bad).unwrap();
        let e = Checkpoint::<f32>::load(&path).unwrap_err().to_string();
        assert!(
            e.contains(&format!("tensor `{name}`")) && e.contains("model.safetensors"),
            "{e}"
        );
    }
    let text = String::from_utf8_lossy(&good[8..8 + header_len]).into_owned();
    let key = "hidden\\\":[8,8]";
    let at = text.find(key).expect("the architecture in the header") + key.len() - 4;
    let mut bad = good.clone();
    bad[8 + at] = b'9'; // hidden [8,8] -> [9,8]: valid JSON, a wrong model
    std::fs::write(&path, &bad).unwrap();
    let e = Checkpoint::<f32>::load(&path).unwrap_err().to_string();
    assert!(e.contains("metadata does not match its checksum"), "{e}");
    // The hole fuzzing found: one flipped bit in the `checksums` key is not an old file.
    let key_at = text.find("checksums").unwrap();
    let mut bad = good.clone();
    bad[8 + key_at + 2] ^= 0x01;
    std::fs::write(&path, &bad).unwrap();
    let e = Checkpoint::<f32>::load(&path).unwrap_err().to_string();
    assert!(e.contains("checksum"), "{e}");
    // Both keys damaged (what fuzzing found next), or a file without checksums (as written
    // before they existed), is refused: neither can pass for a checked file.
    let mut both = good.clone();
    for key in ["checksums", "integrity"] {
        both[8 + text.find(key).unwrap() + 4] = b']';
    }
    let mut plain = header.clone();
    let meta = plain["__metadata__"].as_object_mut().unwrap();
    meta.remove("checksums");
    meta.remove("integrity");
    let plain_header = serde_json::to_vec(&plain).unwrap();
    let mut old = (plain_header.len() as u64).to_le_bytes().to_vec();
    old.extend(&plain_header);
    old.extend(&good[8 + header_len..]);
    for bytes in [both, old] {
        std::fs::write(&path, &bytes).unwrap();
        let e = Checkpoint::<f32>::load(&path).unwrap_err().to_string();
        assert!(e.contains("no checksum table"), "{e}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn mlp_inference_equals_the_graph_forward() {
    let rng = &mut StdRng::seed_from_u64(3);
    for bt in [0, 3] {
        let mlp = Mlp::new(7, &[32, 16], 5).with_bias_transform(bt);
        let init: Params<f32> = mlp.init(rng);
        let params = init.with_values(
            init.values()
                .iter()
                .map(|t| t.zip(&random(rng, t.shape()), |a, b| a + 0.1 * b))
                .collect(),
        );
        let mut inference = MlpInference::new(&mlp, &params);
        for rows in [1, 130, 300] {
            let x = random(rng, (rows, 7));
            let expected = mlp.forward(&params.vars, &Var::constant(x.clone()));
            let mut out = vec![0.0; rows * 5];
            inference.forward(x.data(), &mut out);
            let diff = expected
                .value()
                .zip(&Tensor::from_vec(out, (rows, 5)), |a, b| a - b)
                .max_abs();
            assert!(diff < 1e-5, "bias transform {bt}, {rows} rows: differs by {diff}");
        }
    }
}

/// ‖got − want‖ / ‖want‖.
fn relative_error(got: &[f32], want: &[f32]) -> f32 {
    let norm = |v: &mut dyn Iterator<Item = f32>| v.map(|x| x * x).sum::<f32>().sqrt();
    norm(&mut got.iter().zip(want).map(|(a, b)| a - b)) / norm(&mut want.iter().copied())
}

/// AMX exists only on recent Intel CPUs; elsewhere the bf16 tests have nothing to run.
fn amx_or_skip() -> bool {
    if !amx::available() {
        eprintln!("skipped: no AMX-BF16 on this machine");
    }
    amx::available()
}

#[test]
fn amx_gemm_sums_the_bf16_products_exactly_up_to_f32_rounding() {
    if !amx_or_skip() {
        return;
    }
    let rng = &mut StdRng::seed_from_u64(11);
    for len in [1, 100, 4096] {
        let buffer = amx::Buffer::zeros(len);
        assert!(buffer.len() == len && (buffer.as_ptr() as usize).is_multiple_of(64) && buffer.iter().all(|&v| v == 0));
    }
    // Padded shapes, several row passes, row strides wider than the matrices.
    for (m, k, n, extra) in [(32, 32, 32, 0), (160, 512, 512, 0), (64, 26, 20, 32), (32, 7, 50, 64)] {
        let b = random(rng, (k, n));
        let packed = amx::Packed::new(b.data(), k, n);
        let (kp, np) = (packed.rows(), packed.cols());
        assert!(kp % 32 == 0 && np % 32 == 0 && kp >= k && np >= n);
        let (lda, ldc) = (kp + extra, np + extra);
        let mut a = vec![0u16; m * lda];
        for (i, row) in a.chunks_exact_mut(lda).enumerate() {
            for (j, v) in row[..k].iter_mut().enumerate() {
                *v = amx::bf16(((i * 31 + j * 7) % 19) as f32 / 9.5 - 1.0);
            }
        }
        let mut c = vec![f32::NAN; m * ldc];
        amx::gemm(&mut c, ldc, &a, lda, &packed, m);
        for i in 0..m {
            for j in 0..np {
                let (mut sum, mut size) = (0.0f64, 0.0f64);
                for l in 0..k.min(kp) {
                    let w = if j < n {
                        amx::f32_of(amx::bf16(b.data()[l * n + j])) as f64
                    } else {
                        0.0
                    };
                    let p = amx::f32_of(a[i * lda + l]) as f64 * w;
                    sum += p;
                    size += p.abs();
                }
                let got = c[i * ldc + j] as f64;
                assert!(
                    (got - sum).abs() <= 1e-6 * size + 1e-30,
                    "{m}×{k}×{n}: c[{i}][{j}] = {got}, the bf16 products sum to {sum}"
                );
            }
        }
    }
}

#[test]
fn amx_epilogue_rounds_like_the_scalar_bf16() {
    if !amx_or_skip() {
        return;
    }
    let mut block = amx::Block([0.0; 1024]);
    for (i, v) in block.0.iter_mut().enumerate() {
        // Ties, negatives, tiny and large values, a NaN.
        *v = match i % 5 {
            0 => 1.0 + (i as f32) * 2f32.powi(-8),
            1 => -(i as f32),
            2 => (i as f32) * 1e-30,
            3 => (i as f32) * 1e30,
            _ => (i as f32).sin(),
        };
    }
    block.0[7] = f32::NAN;
    let bias: Vec<f32> = (0..32).map(|j| j as f32 * 0.01 - 0.1).collect();
    let ldd = 40;
    let mut dst = vec![7u16; 32 * ldd];
    amx::bias_relu_bf16(&block, &bias, &mut dst, ldd);
    for i in 0..32 {
        for j in 0..32 {
            let want = amx::bf16((block.0[i * 32 + j] + bias[j]).max(0.0));
            assert_eq!(dst[i * ldd + j], want, "row {i} column {j}");
        }
        assert!(
            dst[i * ldd + 32..(i + 1) * ldd].iter().all(|&v| v == 7),
            "row {i}: wrote past its 32 columns"
        );
    }
}

#[test]
fn bf16_mlp_stays_within_bf16_rounding_of_f32() {
    if !amx_or_skip() {
        return;
    }
    let rng = &mut StdRng::seed_from_u64(5);
    // The planning shape: 26 inputs (+ a bias transform), 3 × 512, 20 outputs.
    let mlp = Mlp::new(26, &[512, 512, 512], 20).with_bias_transform(3);
    let params: Params<f32> = mlp.init(rng);
    let exact = MlpWeights::new(&mlp, &params);
    let fast = MlpBf16::new(&mlp, &params).unwrap();
    assert_eq!(
        (fast.inputs(), fast.outputs(), fast.macs_per_row()),
        (exact.inputs(), exact.outputs(), exact.macs_per_row())
    );
    let (mut se, mut sf) = (exact.scratch(200), fast.scratch(200));
    for rows in [1, 33, 200] {
        let x = random(rng, (rows, 26));
        let (mut want, mut got) = (vec![0.0; rows * 20], vec![0.0; rows * 20]);
        exact.forward_chunk(&mut se, x.data(), &mut want);
        fast.forward_chunk(&mut sf, x.data(), &mut got);
        // Four layers, each rounding its input and weights to 8 bits of mantissa (2⁻⁹ relative):
        // a few parts in a thousand in all. A packing or padding mistake is off by order one.
        let err = relative_error(&got, &want);
        assert!(err < 1e-2, "{rows} rows: bf16 is off by {err} of the outputs' norm");
        assert!(got.iter().all(|v| v.is_finite()));
    }
}

#[test]
fn bf16_lstm_stays_within_bf16_rounding_of_f32_over_a_horizon() {
    if !amx_or_skip() {
        return;
    }
    let rng = &mut StdRng::seed_from_u64(8);
    // The planning shape (2 × 256) and one whose widths are not multiples of a tile (2 × 20).
    for hd in [256, 20] {
        let lstm = Lstm::new(26, hd, 2, 20);
        let params: Params<f32> = lstm.init(rng);
        let exact = LstmWeights::new(&lstm, &params);
        let fast = LstmBf16::new(&lstm, &params).unwrap();
        assert_eq!(
            (fast.inputs(), fast.outputs(), fast.macs_per_row()),
            (exact.inputs(), exact.outputs(), exact.macs_per_row())
        );
        let rows = 40;
        let (mut se, mut sf) = (exact.scratch(rows), fast.scratch(rows));
        let h0: Vec<Vec<f32>> = (0..2).map(|_| random(rng, (1, hd)).data().to_vec()).collect();
        exact.reset_chunk(&mut se, &h0, &h0);
        fast.reset_chunk(&mut sf, &h0, &h0);
        for t in 0..15 {
            let x = random(rng, (rows, 26));
            let (mut want, mut got) = (vec![0.0; rows * 20], vec![0.0; rows * 20]);
            exact.step_chunk(&mut se, x.data(), &mut want);
            fast.step_chunk(&mut sf, x.data(), &mut got);
            let err = relative_error(&got, &want);
            assert!(
                err < 1e-2,
                "hidden {hd}, step {t}: bf16 is off by {err} of the outputs' norm"
            );
        }
        let ((he, _), (hf, _)) = (se.row_state(3, hd), sf.row_state(3, hd));
        let drift = he[1].iter().zip(&hf[1]).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
        assert!(drift < 5e-3, "hidden {hd}: the state drifted by {drift} in 15 steps");
    }
}

#[test]
fn lstm_inference_equals_the_graph_steps() {
    let rng = &mut StdRng::seed_from_u64(4);
    let lstm = Lstm::new(4, 16, 2, 3);
    let params: Params<f32> = lstm.init(rng);
    let rows = 200;
    // Every row starts from the same non-zero state, as MPC candidates do.
    let h0: Vec<Vec<f32>> = (0..2).map(|_| random(rng, (1, 16)).to_vec()).collect();
    let c0: Vec<Vec<f32>> = (0..2).map(|_| random(rng, (1, 16)).to_vec()).collect();
    let mut state = dynamics::LstmState {
        h: h0
            .iter()
            .map(|v| Var::constant(Tensor::from_vec(v.clone(), (1, 16)).broadcast_to((rows, 16))))
            .collect(),
        c: c0
            .iter()
            .map(|v| Var::constant(Tensor::from_vec(v.clone(), (1, 16)).broadcast_to((rows, 16))))
            .collect(),
    };
    let mut inference = LstmInference::new(&lstm, &params);
    inference.reset(rows, &h0, &c0);
    for _ in 0..4 {
        let x = random(rng, (rows, 4));
        let (y, next) = lstm.step(&params.vars, &Var::constant(x.clone()), &state);
        state = next;
        let mut out = vec![0.0; rows * 3];
        inference.step(x.data(), &mut out);
        let diff = y.value().zip(&Tensor::from_vec(out, (rows, 3)), |a, b| a - b).max_abs();
        assert!(diff < 1e-5, "differs by {diff}");
    }
}

#[test]
fn fast_tanh_is_within_a_few_ulp() {
    let mut worst = 0.0f32;
    for i in -200_000..=200_000 {
        let x = i as f32 * 1e-4;
        let (fast, exact) = (dynamics::kernels::tanh_f32(x), x.tanh());
        worst = worst.max((fast - exact).abs());
        assert!(
            (fast - exact).abs() <= 4.0 * f32::EPSILON * exact.abs().max(1e-3),
            "tanh({x}): {fast} vs {exact}"
        );
    }
    assert!(worst > 0.0, "an approximation, not a call to tanh");
    assert_eq!(dynamics::kernels::tanh_f32(100.0), 1.0);
    assert_eq!(dynamics::kernels::tanh_f32(-100.0), -1.0);
}
