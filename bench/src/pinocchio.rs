//! Pinocchio's C++ ABA and RNEA as peers of the generated `aba` and `rnea` (issue #19): each
//! model's chain or tree, read from its `.icm` file by icc itself, is built as a
//! `pinocchio::Model` by `bench/peers/pinocchio_peer.cpp` (compiled by `bench/peers/setup`
//! against the `pin` wheel's headers, -O3) and called through its C ABI, after checking that it
//! computes icc's numbers.

use std::ffi::c_void;
use std::hint::black_box;
use std::path::Path;

use crate::peers::{self, Library};
use crate::timing::measure_pair;
use crate::{fail, wanted, wobble, Options, Table};

type New = unsafe extern "C" fn(
    i32,
    *const i32,
    *const i32,
    *const i32,
    *const f64,
    *const f64,
    *const f64,
    *const f64,
    *const f64,
) -> *mut c_void;
type Dyn = unsafe extern "C" fn(*mut c_void, *const f64, *const f64, *const f64, *mut f64);
type Free = unsafe extern "C" fn(*mut c_void);

/// The ops with a Pinocchio peer: (op, model file, plant, Pinocchio's function).
const OPS: [(&str, &str, &str, &str); 12] = [
    ("tulip3.aba", "bench/tulip3", "tulip3", "pin_aba"),
    ("chain3.aba", "bench/chain3", "chain3", "pin_aba"),
    ("chain6.aba", "bench/chain6", "chain6", "pin_aba"),
    ("chain12.aba", "bench/chain12", "chain12", "pin_aba"),
    ("chain24.aba", "bench/chain24", "chain24", "pin_aba"),
    ("arms.aba", "arms", "arms", "pin_aba"),
    ("tulip3.rnea", "bench/tulip3", "tulip3", "pin_rnea"),
    ("chain3.rnea", "bench/chain3", "chain3", "pin_rnea"),
    ("chain6.rnea", "bench/chain6", "chain6", "pin_rnea"),
    ("chain12.rnea", "bench/chain12", "chain12", "pin_rnea"),
    ("chain24.rnea", "bench/chain24", "chain24", "pin_rnea"),
    ("arms.rnea", "arms", "arms", "pin_rnea"),
];

/// One model built in Pinocchio.
struct Peer {
    handle: *mut c_void,
    call: Dyn,
    free: Free,
    n: usize,
}

impl Drop for Peer {
    fn drop(&mut self) {
        // SAFETY: the model `pin_new` made, freed once.
        unsafe { (self.free)(self.handle) }
    }
}

impl Peer {
    fn call(&self, q: &[f64], qd: &[f64], x: &[f64], out: &mut [f64]) {
        assert!(
            q.len() == self.n && qd.len() == self.n && x.len() == self.n && out.len() == self.n
        );
        // SAFETY: a live model of n joints and four arrays of n numbers.
        unsafe {
            (self.call)(
                self.handle,
                q.as_ptr(),
                qd.as_ptr(),
                x.as_ptr(),
                out.as_mut_ptr(),
            )
        }
    }
}

/// The chain of `models/<file>.icm`'s plant `plant` as Pinocchio's arrays, at the nominal
/// parameters.
fn build(lib: &Library, file: &str, plant: &str, function: &str) -> Result<Peer, String> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../models/{file}.icm"));
    let (_, model) = icc::load(&path);
    let model = model.map_err(|_| format!("{} does not load", path.display()))?;
    let p = model.plant(plant).ok_or(format!("no plant {plant}"))?;
    let icc::ir::PlantKind::Chain(chain) = &p.kind else {
        return Err(format!("{plant} is not a chain"));
    };
    let params = p.param_values(None);
    let env = icc::ir::Env {
        params: &params,
        coords: &[],
        vels: &[],
        states: &[],
        inputs: &[],
    };
    let n = chain.joints.len();
    let triple = |f: &dyn Fn(&icc::ir::Link) -> &[icc::ir::Expr; 3]| -> Vec<f64> {
        chain
            .links
            .iter()
            .flat_map(|l| f(l).iter().map(|e| e.eval(&env)))
            .collect()
    };
    let parent: Vec<i32> = chain
        .links
        .iter()
        .map(|l| l.parent.map_or(-1, |p| p as i32))
        .collect();
    let kind: Vec<i32> = chain
        .joints
        .iter()
        .map(|j| i32::from(j.kind == icc::ir::JointKind::Prismatic))
        .collect();
    let axis: Vec<i32> = chain.joints.iter().map(|j| j.axis as i32).collect();
    let (origin, com, inertia) = (
        triple(&|l| &l.origin),
        triple(&|l| &l.com),
        triple(&|l| &l.inertia),
    );
    let mass: Vec<f64> = chain.links.iter().map(|l| l.mass.eval(&env)).collect();
    // SAFETY: the library's `pin_new`, `pin_free` and `pin_aba`/`pin_rnea` signatures; every array has n
    // (or 3n, or 3) numbers as pin_new reads them.
    let (handle, call, free) = unsafe {
        let new = std::mem::transmute::<*mut c_void, New>(lib.symbol("pin_new")?);
        let call = std::mem::transmute::<*mut c_void, Dyn>(lib.symbol(function)?);
        let free = std::mem::transmute::<*mut c_void, Free>(lib.symbol("pin_free")?);
        let h = new(
            n as i32,
            parent.as_ptr(),
            kind.as_ptr(),
            axis.as_ptr(),
            origin.as_ptr(),
            mass.as_ptr(),
            com.as_ptr(),
            inertia.as_ptr(),
            chain.gravity.as_ptr(),
        );
        (h, call, free)
    };
    Ok(Peer {
        handle,
        call,
        free,
        n,
    })
}

/// Pinocchio's timings of the ABA and RNEA ops that ran, each interleaved with icc's and
/// carrying `icc_over_peer`.
pub fn run(o: &Options) -> serde_json::Value {
    let lib = match peers::built(
        "libpinocchio_peer.so",
        "python3, pip install pin cmeel-eigen and a C++ compiler",
    ) {
        Ok(lib) => lib,
        Err(why) => {
            eprintln!("peers: Pinocchio is not available, running without it: {why}");
            return serde_json::json!({"unavailable": why});
        }
    };
    let mut timed = serde_json::Map::new();
    for (op, file, plant, function) in OPS {
        if !wanted(o, op) {
            continue;
        }
        let peer = build(&lib, file, plant, function)
            .unwrap_or_else(|e| fail(&format!("Pinocchio {op}: {e}")));
        let n = peer.n;
        let inputs = Table::new(move |k| {
            let v = |off: usize, s: f64| -> Vec<f64> {
                (0..n).map(|i| s * wobble(k, i + off)).collect()
            };
            (v(0, 0.3), v(n, 0.5), v(2 * n, 1.0))
        });
        if let Err(e) = agrees(op, &peer, &inputs) {
            fail(&format!(
                "Pinocchio's {op} does not compute what icc's does: {e}"
            ));
        }
        let mut out = vec![0.0; n];
        let (icc, t, ratio) = measure_pair(o.quick, crate::op(op), |k| {
            let (q, qd, x) = inputs.at(k);
            peer.call(black_box(q), black_box(qd), black_box(x), &mut out);
            black_box(&out);
        });
        timed.insert(
            op.into(),
            serde_json::json!({"median_ns": t.median_ns, "min_ns": t.min_ns, "iters": t.iters,
                "icc_median_ns": icc.median_ns, "icc_over_peer": ratio}),
        );
    }
    serde_json::Value::Object(timed)
}

/// Pinocchio's numbers against icc's generated function for `op` on the bench's inputs.
fn agrees(
    op: &str,
    peer: &Peer,
    inputs: &Table<(Vec<f64>, Vec<f64>, Vec<f64>)>,
) -> Result<(), String> {
    for k in 0..64 {
        let (q, qd, x) = inputs.at(k);
        let mut theirs = vec![0.0; peer.n];
        peer.call(q, qd, x, &mut theirs);
        let ours = crate::chain_fn(op, q, qd, x).ok_or(format!("no icc function for {op}"))?;
        for (i, (a, b)) in ours.iter().zip(&theirs).enumerate() {
            if (a - b).abs() > 1e-9 * (1.0 + b.abs()) {
                return Err(format!("input {k}, joint {i}: icc {a}, Pinocchio {b}"));
            }
        }
    }
    Ok(())
}
