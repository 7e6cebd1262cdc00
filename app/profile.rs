//! A sampling profile of the CPU time a piece of code spends, by kind of tensor operation:
//! pprof's SIGPROF sampler (every thread, rayon's workers included), each sample
//! charged to the innermost frame of its stack that names an operation.

use std::collections::BTreeMap;

/// Kinds of operation with the symbol fragments that name each, by precedence: a sample goes
/// to the first kind that any frame of its stack names (so gemm's kernel called by a conv is
/// the conv's time, an allocation or a layout copy inside any op is allocation or copy).
const KINDS: &[(&str, &[&str])] = &[
    (
        "allocation",
        &[
            "mi_malloc",
            "mi_free",
            "mi_heap",
            "_mi_",
            "mi_zalloc",
            "mi_realloc",
            "__rust_alloc",
            "__rust_dealloc",
            "__rust_realloc",
            "alloc::raw_vec",
            "_int_malloc",
            "_int_free",
            "munmap",
            "page_fault",
        ],
    ),
    (
        "global-norm clip",
        &[
            "clip_global_norm",
            "SumSquares",
            "optim::Scale",
            "sum_squares",
            "TakeGrads",
        ],
    ),
    ("AdamW", &["burn_optim", "AdaptiveMomentumW", "adamw::"]),
    (
        "reshape / permute / copy",
        &[
            "reshape",
            "permute",
            "swap_dims",
            "into_contiguous",
            "to_contiguous",
            "contiguous",
            "slice_assign",
            "float_slice",
            "float_cat",
            "cat::",
            "expand",
            "narrow",
            "repeat",
            "copy_strided",
            "strided",
        ],
    ),
    (
        "conv",
        &["conv2d", "conv3d", "im2col", "conv_", "kernels::conv::"],
    ),
    ("matmul", &["gemm", "float_matmul", "matmul"]),
    ("softmax", &["softmax"]),
    ("layer norm", &["layer_norm"]),
    ("ReLU / GELU", &["relu", "gelu"]),
    (
        "gather / select / scatter",
        &["gather", "select", "scatter", "embedding"],
    ),
    (
        "reduction (sum / mean / max)",
        &[
            "float_sum",
            "sum_dim",
            "float_mean",
            "mean_dim",
            "reduce",
            "max_dim",
            "argmax",
            "float_var",
        ],
    ),
    (
        "elementwise",
        &[
            "binary",
            "unary",
            "float_add",
            "float_sub",
            "float_mul",
            "float_div",
            "float_exp",
            "float_log",
            "float_sqrt",
            "float_powf",
            "float_neg",
            "float_abs",
            "mask_fill",
            "mask_where",
            "clamp",
            "zip",
            "scalar",
            "float_equal",
            "lower",
            "greater",
        ],
    ),
    (
        "autodiff bookkeeping",
        &["burn_autodiff", "Gradients", "Checkpointer", "graph"],
    ),
    (
        "tabletop simulation (physics, tasks)",
        &[
            "env::tabletop::physics",
            "env::tabletop::tasks",
            "env::tabletop::scene",
        ],
    ),
    (
        "batch (sampling, rendering, patchify)",
        &[
            "tiny_skia",
            "patchify",
            "groot_core::train::batch",
            "render",
        ],
    ),
];

/// What takes a sample whose stack names none of the kinds.
const OTHER: &str = "other";

/// Samples per kind, and per (kind, symbol) of the frame that decided it (the innermost
/// symbol for "other").
#[derive(Default)]
pub struct Profile {
    pub kinds: BTreeMap<&'static str, u64>,
    pub symbols: BTreeMap<(&'static str, String), u64>,
    pub samples: u64,
}

/// Sampling frequency (Hz).
const FREQUENCY: i32 = 997;

/// Runs `work` under the sampler and adds its samples to `profile`.
pub fn sample<T>(profile: &mut Profile, work: impl FnOnce() -> T) -> anyhow::Result<T> {
    let guard = pprof::ProfilerGuardBuilder::default()
        .frequency(FREQUENCY)
        .blocklist(&["libc", "libgcc", "pthread", "vdso"])
        .build()
        .map_err(|e| anyhow::anyhow!("starting the profiler: {e}"))?;
    let out = work();
    let report = guard
        .report()
        .build()
        .map_err(|e| anyhow::anyhow!("reading the profile: {e}"))?;
    for (frames, &count) in &report.data {
        let names: Vec<String> = frames
            .frames
            .iter()
            .flatten()
            .map(|s| s.name())
            .filter(|n| !is_sampler(n))
            .collect();
        let count = count.max(0) as u64;
        let (kind, frame) = classify(&names);
        let symbol = frame
            .or(names.first())
            .map_or_else(|| "?".into(), |s| short(s));
        *profile.kinds.entry(kind).or_default() += count;
        *profile.symbols.entry((kind, symbol)).or_default() += count;
        profile.samples += count;
    }
    Ok(out)
}

/// Frames of the sampler's own signal handler, at the top of every stack.
fn is_sampler(name: &str) -> bool {
    name.starts_with("pprof::") || name.contains("perf_signal_handler") || name == "__restore_rt"
}

/// The first kind that a frame of the stack names, and the innermost such frame (stacks run
/// from the leaf outwards).
pub fn classify(frames: &[String]) -> (&'static str, Option<&String>) {
    KINDS
        .iter()
        .find_map(|(kind, fragments)| {
            frames
                .iter()
                .find(|frame| fragments.iter().any(|f| frame.contains(f)))
                .map(|frame| (*kind, Some(frame)))
        })
        .unwrap_or((OTHER, None))
}

/// A symbol without its generic arguments and hash, for the "other" listing.
fn short(symbol: &str) -> String {
    let mut out = String::new();
    let mut depth = 0;
    for c in symbol.chars() {
        match c {
            '<' => depth += 1,
            '>' => depth -= 1,
            _ if depth == 0 => out.push(c),
            _ => {}
        }
    }
    out.chars().take(90).collect()
}

impl Profile {
    /// Each kind's share of the samples, largest first.
    pub fn rows(&self) -> Vec<(String, f64)> {
        let total = self.samples.max(1) as f64;
        let mut rows: Vec<(String, f64)> = self
            .kinds
            .iter()
            .map(|(k, &n)| (k.to_string(), n as f64 / total))
            .collect();
        rows.sort_by(|a, b| b.1.total_cmp(&a.1));
        rows
    }

    /// Each kind's share, largest first, with its `symbols` commonest symbols beneath it:
    /// the table the bench commands print.
    pub fn table(&self, symbols: usize) -> String {
        let mut out = String::new();
        for (kind, share) in self.rows() {
            out += &format!("    {:<38} {:>5.1}%\n", kind, 100.0 * share);
            for (symbol, share) in self.top_symbols(&kind, symbols) {
                out += &format!("        {:>5.1}% {symbol}\n", 100.0 * share);
            }
        }
        out
    }

    /// The symbols that took the most samples of `kind`, with their share of all samples.
    pub fn top_symbols(&self, kind: &str, count: usize) -> Vec<(String, f64)> {
        let total = self.samples.max(1) as f64;
        let mut rows: Vec<(String, f64)> = self
            .symbols
            .iter()
            .filter(|((k, _), _)| *k == kind)
            .map(|((_, s), &n)| (s.clone(), n as f64 / total))
            .collect();
        rows.sort_by(|a, b| b.1.total_cmp(&a.1));
        rows.truncate(count);
        rows
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stack(frames: &[&str]) -> Vec<String> {
        frames.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn a_sample_goes_to_the_first_kind_its_stack_names() {
        // gemm's kernel inside a conv's im2col product is conv's time.
        let conv = stack(&[
            "gemm_f32::microkernel::x86::avx",
            "gemm_common::gemm::gemm_basic_generic",
            "burn_flex::ops::conv::conv3d_impl",
            "burn_autodiff::ops::module::Conv2DBackward::backward",
        ]);
        assert_eq!(classify(&conv), ("conv", Some(&conv[2])));
        let matmul = stack(&[
            "gemm_f32::microkernel::x86::avx",
            "burn_flex::ops::matmul::matmul_f32",
            "burn_autodiff::runtime::graph::execute",
        ]);
        assert_eq!(classify(&matmul).0, "matmul");
        // An allocation anywhere inside an op is the allocator's time.
        let alloc = stack(&[
            "_mi_page_malloc",
            "mi_malloc",
            "burn_flex::ops::binary::add",
        ]);
        assert_eq!(classify(&alloc).0, "allocation");
        assert_eq!(
            classify(&stack(&["main", "std::rt::lang_start"])),
            (OTHER, None)
        );
    }

    #[test]
    fn other_is_listed_by_its_symbol_without_generics() {
        assert_eq!(
            short("core::ptr::drop_in_place<alloc::vec::Vec<f32>>"),
            "core::ptr::drop_in_place"
        );
    }
}
