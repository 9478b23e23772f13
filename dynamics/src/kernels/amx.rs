//! bf16 matrix products on Intel AMX tiles (Sapphire Rapids and later): `c = a · b` with `a` and
//! `b` rounded to bf16 and every product summed in f32. One `tdpbf16ps` is a 16×32 by 32×16
//! product, so a core runs several times the f32 AVX-512 GEMM's rate. Only the opt-in bf16
//! planning path uses it ([`crate::infer::MlpBf16`], [`crate::infer::LstmBf16`]); training and f32
//! inference never do.

use std::sync::OnceLock;

/// The kernel computes 32×32 blocks of `c` (2×2 tiles of 16×16 f32): `m`, and the packed
/// matrix's rows and columns, are multiples of this.
pub const BLOCK: usize = 32;

/// Rows of `a` per pass over `b`'s column blocks, so that they stay in L2 while `b`'s block
/// (up to 32 KB for 512 rows) stays in L1. Alone, 128 rows ran 1.8× faster than 256; in the
/// planner, 64 to 256 measure within noise.
const ROWS_PER_PASS: usize = 128;

/// Whether this CPU has AMX-BF16 and the OS gave this process the tile state (asked once).
pub fn available() -> bool {
    static OK: OnceLock<bool> = OnceLock::new();
    *OK.get_or_init(detect)
}

#[cfg(all(target_arch = "x86_64", target_os = "linux"))]
fn detect() -> bool {
    const ARCH_REQ_XCOMP_PERM: libc::c_long = 0x1023;
    const XFEATURE_XTILEDATA: libc::c_long = 18;
    let leaf7 = std::arch::x86_64::__cpuid_count(7, 0);
    let (amx_bf16, amx_tile) = (leaf7.edx & (1 << 22) != 0, leaf7.edx & (1 << 24) != 0);
    // Linux hands out the 8 KB of tile registers only to a process that asks for them. Every AMX
    // CPU has AVX-512 (with its bf16 conversions) as well; the epilogues rely on it.
    amx_bf16
        && amx_tile
        && std::arch::is_x86_feature_detected!("avx512bf16")
        && std::arch::is_x86_feature_detected!("avx512bw")
        && unsafe { libc::syscall(libc::SYS_arch_prctl, ARCH_REQ_XCOMP_PERM, XFEATURE_XTILEDATA) } == 0
}

#[cfg(not(all(target_arch = "x86_64", target_os = "linux")))]
fn detect() -> bool {
    false
}

/// `x` rounded to the nearest bf16 (ties to even), as its bits; NaN stays NaN.
#[inline(always)]
pub fn bf16(x: f32) -> u16 {
    let b = x.to_bits();
    if x.is_nan() {
        0x7fc0
    } else {
        ((b + 0x7fff + ((b >> 16) & 1)) >> 16) as u16
    }
}

/// The f32 value of bf16 bits.
#[inline(always)]
pub fn f32_of(b: u16) -> f32 {
    f32::from_bits((b as u32) << 16)
}

/// `dst = bf16(src)`, vectorized with AVX-512 (which [`available`] implies).
pub fn to_bf16(dst: &mut [u16], src: &[f32]) {
    assert!(available(), "amx::to_bf16: this CPU or OS has no AMX-BF16 tiles");
    assert_eq!(dst.len(), src.len());
    // SAFETY: `available` checked AVX-512BW.
    unsafe { x86::to_bf16_avx512(dst, src) }
}

/// A zeroed buffer of bf16 bits that starts on a 64-byte boundary, so that every tile row of a
/// matrix whose width is a multiple of 32 is one cache line. (From the system allocator a `Vec`
/// starts 16 bytes into a line; every tile row then spans two, and the bf16 plan took 2.2× as long.)
#[derive(Clone)]
pub struct Buffer {
    lines: Vec<Line>,
    len: usize,
}

#[derive(Clone, Copy)]
#[repr(C, align(64))]
struct Line([u16; 32]);

impl Buffer {
    pub fn zeros(len: usize) -> Self {
        Self {
            lines: vec![Line([0; 32]); len.div_ceil(32)],
            len,
        }
    }
}

impl std::ops::Deref for Buffer {
    type Target = [u16];

    fn deref(&self) -> &[u16] {
        // SAFETY: `lines` holds at least `len` contiguous u16 values (a Line is 32 of them, no padding).
        unsafe { std::slice::from_raw_parts(self.lines.as_ptr().cast(), self.len) }
    }
}

impl std::ops::DerefMut for Buffer {
    fn deref_mut(&mut self) -> &mut [u16] {
        // SAFETY: as in `deref`, and `&mut self` makes this the only view.
        unsafe { std::slice::from_raw_parts_mut(self.lines.as_mut_ptr().cast(), self.len) }
    }
}

/// The right-hand matrix of [`gemm`], rounded to bf16, zero-padded to multiples of [`BLOCK`] and
/// laid out as `tdpbf16ps` reads it: per 16-column tile and 32-row step, 16 rows of
/// (row pair × 16 columns) interleaved, 1 KB contiguous.
#[derive(Clone)]
pub struct Packed {
    data: Buffer,
    rows: usize,
    cols: usize,
}

/// `n` rounded up to a multiple of [`BLOCK`]: the rows a product over `n` rows computes.
pub fn round_up(n: usize) -> usize {
    n.div_ceil(BLOCK) * BLOCK
}

impl Packed {
    /// Packs the row-major `rows × cols` matrix `b`.
    pub fn new(b: &[f32], rows: usize, cols: usize) -> Self {
        assert_eq!(
            b.len(),
            rows * cols,
            "amx::Packed: {} values for {rows}×{cols}",
            b.len()
        );
        let (pr, pc) = (round_up(rows), round_up(cols));
        let steps = pr / BLOCK;
        let mut data = Buffer::zeros(pr * pc);
        for k in 0..rows {
            for n in 0..cols {
                let (tile, col) = (n / 16, n % 16);
                let (step, pair, half) = (k / BLOCK, (k % BLOCK) / 2, k % 2);
                data[((tile * steps + step) * 16 + pair) * 32 + col * 2 + half] = bf16(b[k * cols + n]);
            }
        }
        Self {
            data,
            rows: pr,
            cols: pc,
        }
    }

    /// Rows after padding (the `k` of the product).
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Columns after padding (the `n` of the product).
    pub fn cols(&self) -> usize {
        self.cols
    }
}

/// The tile configuration: palette 1, all eight tiles 16 rows × 64 bytes.
#[repr(C, align(64))]
struct TileConfig {
    palette: u8,
    start_row: u8,
    reserved: [u8; 14],
    colsb: [u16; 16],
    rows: [u8; 16],
}

const CONFIG: TileConfig = TileConfig {
    palette: 1,
    start_row: 0,
    reserved: [0; 14],
    colsb: [64, 64, 64, 64, 64, 64, 64, 64, 0, 0, 0, 0, 0, 0, 0, 0],
    rows: [16, 16, 16, 16, 16, 16, 16, 16, 0, 0, 0, 0, 0, 0, 0, 0],
};

/// A 32×32 block of a product, row-major, as [`gemm_blocks`] hands it over.
#[repr(C, align(64))]
pub struct Block(pub [f32; BLOCK * BLOCK]);

/// The bounds every tile load relies on (panics naming the one broken); false when there is
/// nothing to compute.
fn check(a: &[u16], lda: usize, b: &Packed, m: usize) -> bool {
    assert!(available(), "amx::gemm: this CPU or OS has no AMX-BF16 tiles");
    assert_eq!(m % BLOCK, 0, "amx::gemm: {m} rows, not a multiple of {BLOCK}");
    assert!(lda >= b.rows, "amx::gemm: row stride {lda} below the width {}", b.rows);
    assert!(
        m == 0 || a.len() >= (m - 1) * lda + b.rows,
        "amx::gemm: a holds {} values",
        a.len()
    );
    m > 0
}

/// Computes `a · b` (`a`: `m` rows of `b.rows()` bf16 values, row stride `lda`; `m` a multiple
/// of [`BLOCK`]) one 32×32 block at a time and hands each to `epilogue(row, col, block)` while it
/// is in L1, so bias, activation and conversion cost no extra pass over memory. Panics if
/// [`available`] is false.
pub fn gemm_blocks(a: &[u16], lda: usize, b: &Packed, m: usize, mut epilogue: impl FnMut(usize, usize, &Block)) {
    if !check(a, lda, b, m) {
        return;
    }
    // SAFETY: the tiles are available (checked), and every tile load stays inside `a` and
    // `b.data` by the bounds just asserted (a tile reads 16 rows of 64 bytes from a block corner);
    // stores go to a local block.
    unsafe { x86::gemm_tiles(a.as_ptr(), lda, b, m, None, &mut epilogue) }
}

/// `c[i][j] = Σ_k a[i][k] · b[k][j]` for `i < m`, `j < b.cols()`, `k < b.rows()`, on row-major
/// buffers with row strides `lda` (bf16 elements) and `ldc` (f32 elements); see [`gemm_blocks`].
pub fn gemm(c: &mut [f32], ldc: usize, a: &[u16], lda: usize, b: &Packed, m: usize) {
    assert!(ldc >= b.cols, "amx::gemm: row stride {ldc} below the width {}", b.cols);
    assert!(
        m == 0 || c.len() >= (m - 1) * ldc + b.cols,
        "amx::gemm: c holds {} values",
        c.len()
    );
    if !check(a, lda, b, m) {
        return;
    }
    // SAFETY: as in `gemm_blocks`; the tiles are stored straight into `c`, inside it by the
    // bound asserted above (a tile writes 16 rows of 64 bytes from a block corner).
    unsafe { x86::gemm_tiles(a.as_ptr(), lda, b, m, Some((c.as_mut_ptr(), ldc)), &mut |_, _, _| {}) }
}

/// Writes `bf16(relu(block + bias))` (`bias`: the block's 32 columns) to `dst[i * ldd..][..32]`
/// for each row `i`: a hidden layer's epilogue, in AVX-512 (the build targets plain x86-64, whose
/// SSE2 made this a third of the bf16 forward).
pub fn bias_relu_bf16(block: &Block, bias: &[f32], dst: &mut [u16], ldd: usize) {
    assert!(available(), "amx::bias_relu_bf16: this CPU or OS has no AMX-BF16 tiles");
    assert!(bias.len() == BLOCK && dst.len() >= (BLOCK - 1) * ldd + BLOCK);
    // SAFETY: `available` checked AVX512-BF16 (which implies AVX-512F).
    unsafe { x86::bias_relu_bf16_avx512(block, bias, dst, ldd) }
}

/// The instructions themselves; each function's caller has checked [`available`].
#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::{bf16, Block, Packed, TileConfig, BLOCK, CONFIG, ROWS_PER_PASS};
    use std::arch::x86_64::*;

    #[target_feature(enable = "avx512f,avx512bw")]
    pub unsafe fn to_bf16_avx512(dst: &mut [u16], src: &[f32]) {
        for (d, &s) in dst.iter_mut().zip(src) {
            *d = bf16(s);
        }
    }

    #[target_feature(enable = "avx512f,avx512bf16")]
    pub unsafe fn bias_relu_bf16_avx512(block: &Block, bias: &[f32], dst: &mut [u16], ldd: usize) {
        let zero = _mm512_setzero_ps();
        let (b0, b1) = (_mm512_loadu_ps(bias.as_ptr()), _mm512_loadu_ps(bias.as_ptr().add(16)));
        for i in 0..BLOCK {
            let src = block.0.as_ptr().add(i * BLOCK);
            let lo = _mm512_max_ps(_mm512_add_ps(_mm512_load_ps(src), b0), zero);
            let hi = _mm512_max_ps(_mm512_add_ps(_mm512_load_ps(src.add(16)), b1), zero);
            // Rounds to nearest even, as `bf16`.
            let packed = _mm512_cvtne2ps_pbh(hi, lo);
            _mm512_storeu_si512(
                dst.as_mut_ptr().add(i * ldd) as *mut __m512i,
                std::mem::transmute::<__m512bh, __m512i>(packed),
            );
        }
    }

    /// Stores each 32×32 block into `c` (pointer, row stride) when given, else hands it to
    /// `epilogue` from a local block.
    pub unsafe fn gemm_tiles(
        a: *const u16,
        lda: usize,
        b: &Packed,
        m: usize,
        c: Option<(*mut f32, usize)>,
        epilogue: &mut impl FnMut(usize, usize, &Block),
    ) {
        use std::arch::asm;
        let steps = b.rows / BLOCK;
        let (sa, sb) = (lda * 2, 64usize);
        let mut block = Block([0.0; BLOCK * BLOCK]);
        asm!("ldtilecfg [{0}]", in(reg) &CONFIG as *const TileConfig);
        for pass in (0..m).step_by(ROWS_PER_PASS) {
            let pass_end = (pass + ROWS_PER_PASS).min(m);
            for nb in 0..b.cols / BLOCK {
                // The two 16-column tiles of this column block, each `steps` KB.
                let b0 = b.data.as_ptr().add(2 * nb * steps * 512);
                let b1 = b0.add(steps * 512);
                for mb in (pass..pass_end).step_by(BLOCK) {
                    let a0 = a.add(mb * lda);
                    let a1 = a0.add(16 * lda);
                    asm!("tilezero tmm0", "tilezero tmm1", "tilezero tmm2", "tilezero tmm3");
                    for s in 0..steps {
                        asm!(
                            "tileloadd tmm4, [{a0} + {sa}*1]",
                            "tileloadd tmm5, [{a1} + {sa}*1]",
                            "tileloadd tmm6, [{b0} + {sb}*1]",
                            "tileloadd tmm7, [{b1} + {sb}*1]",
                            "tdpbf16ps tmm0, tmm4, tmm6",
                            "tdpbf16ps tmm1, tmm4, tmm7",
                            "tdpbf16ps tmm2, tmm5, tmm6",
                            "tdpbf16ps tmm3, tmm5, tmm7",
                            a0 = in(reg) a0.add(s * BLOCK),
                            a1 = in(reg) a1.add(s * BLOCK),
                            b0 = in(reg) b0.add(s * 512),
                            b1 = in(reg) b1.add(s * 512),
                            sa = in(reg) sa,
                            sb = in(reg) sb,
                            options(nostack, readonly),
                        );
                    }
                    let (c0, ldc) = match c {
                        Some((c, ldc)) => (c.add(mb * ldc + nb * BLOCK), ldc),
                        None => (block.0.as_mut_ptr(), BLOCK),
                    };
                    let sc = ldc * 4;
                    asm!(
                        "tilestored [{c0} + {sc}*1], tmm0",
                        "tilestored [{c1} + {sc}*1], tmm1",
                        "tilestored [{c2} + {sc}*1], tmm2",
                        "tilestored [{c3} + {sc}*1], tmm3",
                        c0 = in(reg) c0,
                        c1 = in(reg) c0.add(16),
                        c2 = in(reg) c0.add(16 * ldc),
                        c3 = in(reg) c0.add(16 * ldc + 16),
                        sc = in(reg) sc,
                        options(nostack),
                    );
                    if c.is_none() {
                        epilogue(mb, nb * BLOCK, &block);
                    }
                }
            }
        }
        // Hands the tile state back, so context switches stop saving it.
        asm!("tilerelease", options(nostack, nomem));
    }
}

/// AMX exists only on x86_64: [`available`] is false elsewhere, so none of these is reached.
#[cfg(not(target_arch = "x86_64"))]
mod x86 {
    use super::{Block, Packed};

    pub unsafe fn to_bf16_avx512(_: &mut [u16], _: &[f32]) {
        unreachable!()
    }

    pub unsafe fn bias_relu_bf16_avx512(_: &Block, _: &[f32], _: &mut [u16], _: usize) {
        unreachable!()
    }

    pub unsafe fn gemm_tiles(
        _: *const u16,
        _: usize,
        _: &Packed,
        _: usize,
        _: Option<(*mut f32, usize)>,
        _: &mut impl FnMut(usize, usize, &Block),
    ) {
        unreachable!()
    }
}
