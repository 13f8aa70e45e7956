//! The two roofs of this machine that docs/performance.md sets the hot passes against:
//! memory bandwidth (a STREAM-style triad `a = b + s·c`, counted as 24 bytes per element,
//! with arrays that fit in the last-level cache and arrays far larger than it) and the peak
//! rate of double-precision fused multiply-adds (12 independent chains of 4-wide AVX2 FMAs
//! per thread), each on one and on two threads. Best of several repetitions, since other
//! jobs only ever make a repetition slower.
//!
//! Run with `cargo bench --bench roofline`.

use std::time::Instant;

use rayon::prelude::*;

/// Best GB/s of the triad over `reps` repetitions of `inner` sweeps of `n`-element arrays.
fn triad(n: usize, reps: u32, inner: u32) -> f64 {
    let b = vec![1.0f64; n];
    let c = vec![2.0f64; n];
    let mut a = vec![0.0f64; n];
    let s = std::hint::black_box(0.5);
    let mut best = f64::INFINITY;
    for _ in 0..reps {
        let t = Instant::now();
        for _ in 0..inner {
            a.par_chunks_mut(1 << 14)
                .zip(b.par_chunks(1 << 14))
                .zip(c.par_chunks(1 << 14))
                .for_each(|((a, b), c)| {
                    for ((a, b), c) in a.iter_mut().zip(b).zip(c) {
                        *a = b + s * c;
                    }
                });
            std::hint::black_box(&mut a);
        }
        best = best.min(t.elapsed().as_secs_f64() / inner as f64);
    }
    assert_eq!(a[n / 2], 2.0);
    24.0 * n as f64 / best / 1e9
}

/// Double-precision GFLOP/s of `iters` rounds of 12 independent 4-wide FMAs on every thread
/// of the current pool (an FMA counts as 2 flops); `None` without AVX2 and FMA.
fn fma_peak(iters: u64) -> Option<f64> {
    #[cfg(target_arch = "x86_64")]
    {
        if !(is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma")) {
            return None;
        }
        #[target_feature(enable = "avx2,fma")]
        unsafe fn chains(iters: u64) -> f64 {
            use std::arch::x86_64::*;
            let m = _mm256_set1_pd(std::hint::black_box(0.999_999_9));
            let k = _mm256_set1_pd(std::hint::black_box(1e-7));
            let mut acc = [_mm256_set1_pd(std::hint::black_box(1.0)); 12];
            for _ in 0..std::hint::black_box(iters) {
                for a in acc.iter_mut() {
                    *a = _mm256_fmadd_pd(*a, m, k);
                }
            }
            let mut out = [0.0; 4];
            let mut sum = _mm256_setzero_pd();
            for a in acc {
                sum = _mm256_add_pd(sum, a);
            }
            _mm256_storeu_pd(out.as_mut_ptr(), sum);
            out.iter().sum()
        }
        let threads = rayon::current_num_threads();
        let mut best = f64::INFINITY;
        for _ in 0..5 {
            let t = Instant::now();
            let s: f64 = (0..threads)
                .into_par_iter()
                // SAFETY: the features were detected above.
                .map(|_| unsafe { chains(std::hint::black_box(iters)) })
                .sum();
            std::hint::black_box(s);
            best = best.min(t.elapsed().as_secs_f64());
        }
        Some(threads as f64 * iters as f64 * 12.0 * 4.0 * 2.0 / best / 1e9)
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = iters;
        None
    }
}

fn main() {
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            // 3 × 2^17 doubles = 3 MiB: in the last-level cache; 3 × 2^25 = 768 MiB: not.
            let cached = triad(1 << 17, 20, 50);
            let memory = triad(1 << 25, 5, 1);
            let peak = fma_peak(20_000_000).map_or("n/a (no AVX2 and FMA)".into(), |g| {
                format!("{g:.1} GFLOP/s")
            });
            println!(
                "{threads} thread(s): triad {cached:.1} GB/s in cache (3 MiB), {memory:.1} GB/s \
                 from memory (768 MiB); FMA peak {peak}"
            );
        });
    }
}
