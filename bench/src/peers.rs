//! The CasADi peer: the C that CasADi generates for the same augmented pendulum (built by
//! `bench/peers/setup` into `target/peers/librotpen_casadi.so`), loaded at run time so that the
//! bench builds and runs without it.

use std::borrow::Cow;
use std::ffi::{c_char, c_int, c_void, CStr, CString};
use std::path::Path;

extern "C" {
    fn dlopen(filename: *const c_char, flag: c_int) -> *mut c_void;
    fn dlsym(handle: *mut c_void, symbol: *const c_char) -> *mut c_void;
    fn dlerror() -> *const c_char;
}

const RTLD_NOW: c_int = 2;

type Eval =
    unsafe extern "C" fn(*const *const f64, *mut *mut f64, *mut i64, *mut f64, c_int) -> c_int;
type Work = unsafe extern "C" fn(*mut i64, *mut i64, *mut i64, *mut i64) -> c_int;
type SparsityOut = unsafe extern "C" fn(i64) -> *const i64;

/// The shared library, open for the life of the process.
pub struct Library(*mut c_void);

impl Library {
    /// Opens `path`; the reason if it cannot.
    pub fn open(path: &Path) -> Result<Library, String> {
        let c = CString::new(path.to_string_lossy().as_bytes()).map_err(|e| e.to_string())?;
        // SAFETY: a NUL-terminated path; dlopen reports failure as NULL.
        let handle = unsafe { dlopen(c.as_ptr(), RTLD_NOW) };
        if handle.is_null() {
            return Err(last_error());
        }
        Ok(Library(handle))
    }

    /// The address of symbol `name`.
    pub fn symbol(&self, name: &str) -> Result<*mut c_void, String> {
        let c = CString::new(name).map_err(|e| e.to_string())?;
        // SAFETY: an open handle and a NUL-terminated name.
        let p = unsafe { dlsym(self.0, c.as_ptr()) };
        if p.is_null() {
            Err(format!("no symbol `{name}`: {}", last_error()))
        } else {
            Ok(p)
        }
    }

    /// CasADi function `name`, ready to call.
    pub fn function(&self, name: &str) -> Result<Function, String> {
        // SAFETY: CasADi's generated signatures for `name`, `name_work` and `name_sparsity_out`.
        let (eval, work, sparsity) = unsafe {
            (
                std::mem::transmute::<*mut c_void, Eval>(self.symbol(name)?),
                std::mem::transmute::<*mut c_void, Work>(self.symbol(&format!("{name}_work"))?),
                std::mem::transmute::<*mut c_void, SparsityOut>(
                    self.symbol(&format!("{name}_sparsity_out"))?,
                ),
            )
        };
        let (mut n_arg, mut n_res, mut n_iw, mut n_w) = (0i64, 0i64, 0i64, 0i64);
        // SAFETY: four counters to write.
        if unsafe { work(&mut n_arg, &mut n_res, &mut n_iw, &mut n_w) } != 0 {
            return Err(format!("`{name}_work` failed"));
        }
        let mut outputs = Vec::new();
        for i in 0..n_res.min(2) {
            // SAFETY: CasADi's compressed-column pattern [rows, cols, colind[cols + 1], row[nnz]],
            // or [rows, cols, 1] for a dense output (colind[0] of a pattern is always 0).
            let pattern = unsafe {
                let p = sparsity(i);
                if p.is_null() {
                    return Err(format!("`{name}` has no output {i}"));
                }
                let (rows, cols) = (*p as usize, *p.add(1) as usize);
                if *p.add(2) == 1 {
                    Pattern {
                        rows,
                        cols,
                        colind: (0..=cols).map(|c| c * rows).collect(),
                        row: (0..rows * cols).map(|k| k % rows).collect(),
                    }
                } else {
                    let colind: Vec<usize> = (0..=cols).map(|k| *p.add(2 + k) as usize).collect();
                    let nnz = colind[cols];
                    let row = (0..nnz).map(|k| *p.add(3 + cols + k) as usize).collect();
                    Pattern {
                        rows,
                        cols,
                        colind,
                        row,
                    }
                }
            };
            outputs.push((vec![0.0; pattern.colind[pattern.cols]], pattern));
        }
        // The outputs' buffers never move (their `Vec`s are not resized), so the result
        // pointers are set once.
        let mut res = vec![std::ptr::null_mut(); n_res.max(2) as usize];
        for (slot, (out, _)) in res.iter_mut().zip(&mut outputs) {
            *slot = out.as_mut_ptr();
        }
        Ok(Function {
            eval,
            args: vec![std::ptr::null(); n_arg.max(2) as usize],
            res,
            iw: vec![0; n_iw as usize],
            w: vec![0.0; n_w as usize],
            outputs,
        })
    }
}

fn last_error() -> String {
    // SAFETY: dlerror returns NULL or a NUL-terminated message.
    let e = unsafe { dlerror() };
    if e.is_null() {
        "unknown error".into()
    } else {
        // SAFETY: as above.
        unsafe { CStr::from_ptr(e) }.to_string_lossy().into_owned()
    }
}

/// A sparse output's compressed-column pattern.
pub struct Pattern {
    rows: usize,
    cols: usize,
    colind: Vec<usize>,
    row: Vec<usize>,
}

/// One generated CasADi function with its work arrays, allocated once.
pub struct Function {
    eval: Eval,
    args: Vec<*const f64>,
    res: Vec<*mut f64>,
    iw: Vec<i64>,
    w: Vec<f64>,
    outputs: Vec<(Vec<f64>, Pattern)>,
}

impl Function {
    /// Evaluates at `inputs` (each dense, column-major, in the function's order: (x, u) for
    /// the model functions); the outputs' non-zeros stay in the function's buffers. CasADi's
    /// status: 0 on success.
    pub fn call(&mut self, inputs: &[&[f64]]) -> c_int {
        for (slot, input) in self.args.iter_mut().zip(inputs) {
            *slot = input.as_ptr();
        }
        // SAFETY: the argument and result pointers and work arrays are sized by `_work`.
        unsafe {
            (self.eval)(
                self.args.as_ptr(),
                self.res.as_mut_ptr(),
                self.iw.as_mut_ptr(),
                self.w.as_mut_ptr(),
                0,
            )
        }
    }

    /// The first two outputs of the last call, dense and column-major (as CasADi takes its
    /// inputs): no copy when CasADi wrote them dense, which its EKF step does.
    pub fn outputs_dense_column_major(&self) -> (Cow<'_, [f64]>, Cow<'_, [f64]>) {
        (dense(&self.outputs[0]), dense(&self.outputs[1]))
    }

    /// Every output of the last call, dense and row-major, one after the other.
    pub fn flat(&self) -> Vec<f64> {
        let mut out = Vec::new();
        for (values, p) in &self.outputs {
            let mut m = vec![0.0; p.rows * p.cols];
            for c in 0..p.cols {
                for k in p.colind[c]..p.colind[c + 1] {
                    m[p.row[k] * p.cols + c] = values[k];
                }
            }
            out.extend(m);
        }
        out
    }
}

/// One output dense and column-major.
fn dense((values, p): &(Vec<f64>, Pattern)) -> Cow<'_, [f64]> {
    if values.len() == p.rows * p.cols {
        return Cow::Borrowed(values.as_slice());
    }
    let mut m = vec![0.0; p.rows * p.cols];
    for c in 0..p.cols {
        for k in p.colind[c]..p.colind[c + 1] {
            m[c * p.rows + p.row[k]] = values[k];
        }
    }
    Cow::Owned(m)
}

/// CasADi's library if `bench/peers/setup` built it, else why not.
pub fn casadi() -> Result<Library, String> {
    built("librotpen_casadi.so", "python3 and pip install casadi")
}

/// `target/peers/<file>` if `bench/peers/setup` built it (which `needs` what it names), else
/// why not.
pub fn built(file: &str, needs: &str) -> Result<Library, String> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../target/peers")
        .join(file);
    if !path.exists() {
        return Err(format!(
            "{} is missing: run bench/peers/setup (needs {needs})",
            path.display()
        ));
    }
    Library::open(&path)
}
