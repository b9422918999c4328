//! Timing an op: batches after a warm-up, alone or interleaved with a second op.

use std::time::{Duration, Instant};

/// One op's result.
pub struct Timing {
    pub median_ns: f64,
    pub min_ns: f64,
    pub iters: u64,
}

/// Times `op(k)` (k counts calls, for varying inputs).
pub fn measure(quick: bool, mut op: impl FnMut(u64)) -> Timing {
    if quick {
        let t = Instant::now();
        op(0);
        let ns = t.elapsed().as_secs_f64() * 1e9;
        return Timing {
            median_ns: ns,
            min_ns: ns,
            iters: 1,
        };
    }
    let mut k = 0u64;
    let warm = Instant::now();
    while warm.elapsed() < Duration::from_millis(30) {
        op(k);
        k += 1;
    }
    let per_call = warm.elapsed().as_secs_f64() / k as f64;
    let batch = ((100e-6 / per_call) as u64).max(1);
    let batches = ((0.3 / (per_call * batch as f64)) as usize).clamp(30, 400);
    let mut per = Vec::with_capacity(batches);
    for _ in 0..batches {
        let t = Instant::now();
        for _ in 0..batch {
            op(k);
            k += 1;
        }
        per.push(t.elapsed().as_secs_f64() * 1e9 / batch as f64);
    }
    per.sort_by(f64::total_cmp);
    Timing {
        median_ns: per[per.len() / 2],
        min_ns: per[0],
        iters: batch * batches as u64,
    }
}

/// Times two ops interleaved: after a warm-up, batches of `a` and `b` (each sized to about
/// 100 µs) alternate, so that a slow spell of a shared machine falls on both. Returns both
/// timings and the median over rounds of a's per-call time over b's.
pub fn measure_pair(
    quick: bool,
    mut a: impl FnMut(u64),
    mut b: impl FnMut(u64),
) -> (Timing, Timing, f64) {
    if quick {
        let (ta, tb) = (measure(true, a), measure(true, b));
        let r = ta.median_ns / tb.median_ns;
        return (ta, tb, r);
    }
    let mut k = 0u64;
    let mut calibrate = |op: &mut dyn FnMut(u64)| {
        let warm = Instant::now();
        let start = k;
        while warm.elapsed() < Duration::from_millis(30) {
            op(k);
            k += 1;
        }
        let per_call = warm.elapsed().as_secs_f64() / (k - start) as f64;
        ((100e-6 / per_call) as u64).max(1)
    };
    let (batch_a, batch_b) = (calibrate(&mut a), calibrate(&mut b));
    let rounds = 300;
    let (mut pa, mut pb, mut ratio) = (Vec::new(), Vec::new(), Vec::new());
    let timed = |op: &mut dyn FnMut(u64), batch: u64, k: &mut u64| {
        let t = Instant::now();
        for _ in 0..batch {
            op(*k);
            *k += 1;
        }
        t.elapsed().as_secs_f64() * 1e9 / batch as f64
    };
    for _ in 0..rounds {
        let ta = timed(&mut a, batch_a, &mut k);
        let tb = timed(&mut b, batch_b, &mut k);
        pa.push(ta);
        pb.push(tb);
        ratio.push(ta / tb);
    }
    let summary = |mut per: Vec<f64>, batch: u64| {
        per.sort_by(f64::total_cmp);
        Timing {
            median_ns: per[per.len() / 2],
            min_ns: per[0],
            iters: batch * rounds as u64,
        }
    };
    ratio.sort_by(f64::total_cmp);
    (
        summary(pa, batch_a),
        summary(pb, batch_b),
        ratio[ratio.len() / 2],
    )
}
