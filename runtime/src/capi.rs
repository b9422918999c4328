//! What the C ABI of every generated crate shares (`icc build --c-abi`, docs/generated-api.md):
//! the codes its functions return and the static storage of one controller instance. It does
//! not depend on the model, so it lives here, compiled and tested once; a generated `capi`
//! crate holds only its controllers' `extern "C"` functions.

use core::cell::UnsafeCell;
use core::mem::MaybeUninit;
use core::sync::atomic::{AtomicBool, Ordering};

use crate::estimate::Status;
use crate::Error;

/// Success.
pub const ICC_OK: i32 = 0;
/// `_init` was not called (or failed).
pub const ICC_E_NOT_INITIALISED: i32 = -1;
/// A required pointer was NULL.
pub const ICC_E_NULL: i32 = -2;
/// A value became NaN or infinite (step: the safe output was written).
pub const ICC_E_NON_FINITE: i32 = -3;
/// A matrix that must be inverted is singular.
pub const ICC_E_SINGULAR: i32 = -4;
/// An iteration did not converge.
pub const ICC_E_NOT_CONVERGED: i32 = -5;
/// No stabilising design: a mode is not stabilisable or detectable.
pub const ICC_E_NOT_STABILIZABLE: i32 = -6;
/// A weight or covariance is not positive definite.
pub const ICC_E_NOT_POSITIVE_DEFINITE: i32 = -7;
/// Sizes exceed the generated capacity.
pub const ICC_E_BAD_DIMENSIONS: i32 = -8;

/// Every code as (name, value, meaning), in the order of the generated header.
pub const CODES: [(&str, i32, &str); 9] = [
    ("ICC_OK", ICC_OK, "Success."),
    (
        "ICC_E_NOT_INITIALISED",
        ICC_E_NOT_INITIALISED,
        "`_init` was not called (or failed).",
    ),
    ("ICC_E_NULL", ICC_E_NULL, "A required pointer was NULL."),
    (
        "ICC_E_NON_FINITE",
        ICC_E_NON_FINITE,
        "A value became NaN or infinite (step: the safe output was written).",
    ),
    (
        "ICC_E_SINGULAR",
        ICC_E_SINGULAR,
        "A matrix that must be inverted is singular.",
    ),
    (
        "ICC_E_NOT_CONVERGED",
        ICC_E_NOT_CONVERGED,
        "An iteration did not converge.",
    ),
    (
        "ICC_E_NOT_STABILIZABLE",
        ICC_E_NOT_STABILIZABLE,
        "No stabilising design: a mode is not stabilisable or detectable.",
    ),
    (
        "ICC_E_NOT_POSITIVE_DEFINITE",
        ICC_E_NOT_POSITIVE_DEFINITE,
        "A weight or covariance is not positive definite.",
    ),
    (
        "ICC_E_BAD_DIMENSIONS",
        ICC_E_BAD_DIMENSIONS,
        "Sizes exceed the generated capacity.",
    ),
];

/// The code of a runtime error.
pub const fn error_code(e: Error) -> i32 {
    match e {
        Error::NonFinite => ICC_E_NON_FINITE,
        Error::Singular => ICC_E_SINGULAR,
        Error::NotConverged => ICC_E_NOT_CONVERGED,
        Error::NotStabilizable => ICC_E_NOT_STABILIZABLE,
        Error::NotPositiveDefinite => ICC_E_NOT_POSITIVE_DEFINITE,
        Error::BadDimensions => ICC_E_BAD_DIMENSIONS,
    }
}

/// The estimator's status in a step report: 0 ok, 1 measurement rejected, 2 covariance
/// repaired, 3 numeric failure.
pub const fn status_code(s: Status) -> i32 {
    match s {
        Status::Ok => 0,
        Status::MeasurementRejected => 1,
        Status::CovarianceRepaired => 2,
        Status::NumericFailure => 3,
    }
}

/// A controller's static storage: no heap, empty until [`Slot::put`] (`_init`).
pub struct Slot<T> {
    ready: AtomicBool,
    value: UnsafeCell<MaybeUninit<T>>,
}

// SAFETY: the C API is documented as called from one context at a time.
unsafe impl<T> Sync for Slot<T> {}

impl<T> Slot<T> {
    /// An empty slot.
    pub const fn new() -> Self {
        Slot {
            ready: AtomicBool::new(false),
            value: UnsafeCell::new(MaybeUninit::uninit()),
        }
    }

    /// Makes `value` the instance (replacing any before it, which is not dropped: controllers
    /// hold no resources); [`ICC_OK`].
    ///
    /// # Safety
    /// No reference from [`Slot::get`] is alive (one calling context).
    pub unsafe fn put(&self, value: T) -> i32 {
        // SAFETY: the caller guarantees exclusive access.
        unsafe { (*self.value.get()).write(value) };
        self.ready.store(true, Ordering::Release);
        ICC_OK
    }

    /// The instance, once [`Slot::put`] has been called.
    ///
    /// # Safety
    /// As for [`Slot::put`]: no other reference from `get` is alive.
    #[allow(clippy::mut_from_ref)]
    pub unsafe fn get(&self) -> Option<&mut T> {
        if self.ready.load(Ordering::Acquire) {
            // SAFETY: written by `put` before `ready`; exclusive by the caller's guarantee.
            Some(unsafe { (*self.value.get()).assume_init_mut() })
        } else {
            None
        }
    }
}

impl<T> Default for Slot<T> {
    fn default() -> Self {
        Self::new()
    }
}

/// Marks a caller-provided context that holds an instance ([`place`] writes it).
const MAGIC: u64 = 0x1CC0_C0E7_E5CE_0003;

/// A controller in memory the caller provides (the context-pointer API: as many instances as
/// the caller has contexts, each used from one context at a time): a marker, then the value.
#[repr(C)]
pub struct Instance<T> {
    magic: u64,
    value: T,
}

/// Bytes a context for a `T` needs.
pub const fn context_size<T>() -> usize {
    core::mem::size_of::<Instance<T>>()
}

/// The alignment a context for a `T` needs.
pub const fn context_align<T>() -> usize {
    core::mem::align_of::<Instance<T>>()
}

/// Whether `ctx` can hold an instance of `T`: not NULL and aligned.
fn usable<T>(ctx: *mut core::ffi::c_void) -> bool {
    !ctx.is_null() && (ctx as usize).is_multiple_of(context_align::<T>())
}

/// Writes `value` into the context `ctx` (the old contents are not read or dropped: a
/// controller holds no resources); [`ICC_OK`], or [`ICC_E_NULL`] for a NULL or misaligned one.
///
/// # Safety
/// `ctx` is NULL or points to [`context_size`] writable bytes no other reference uses.
pub unsafe fn place<T>(ctx: *mut core::ffi::c_void, value: T) -> i32 {
    if !usable::<T>(ctx) {
        return ICC_E_NULL;
    }
    // SAFETY: aligned, large enough and exclusive by the caller's guarantee.
    unsafe {
        ctx.cast::<Instance<T>>().write(Instance {
            magic: MAGIC,
            value,
        })
    };
    ICC_OK
}

/// The instance in `ctx`, if [`place`] put one there (`None` for a NULL, misaligned or
/// never-initialised context, so that `_step_in` on fresh memory is an error, not a crash).
///
/// # Safety
/// `ctx` is NULL or points to [`context_size`] bytes no other reference uses, every one of
/// them initialised (zeroed memory, or an instance).
#[allow(clippy::mut_from_ref)]
pub unsafe fn instance<'a, T>(ctx: *mut core::ffi::c_void) -> Option<&'a mut T> {
    if !usable::<T>(ctx) {
        return None;
    }
    let inst = ctx.cast::<Instance<T>>();
    // SAFETY: aligned and readable by the caller's guarantee; the marker is read first, and
    // only a context whose marker `place` wrote is taken as holding a value.
    unsafe {
        if core::ptr::addr_of!((*inst).magic).read() != MAGIC {
            return None;
        }
        Some(&mut (*inst).value)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The codes are distinct, zero only for success, and every runtime error maps to the
    /// negative code listed under its own name.
    #[test]
    fn every_error_has_its_own_listed_code() {
        for (i, a) in CODES.iter().enumerate() {
            for b in &CODES[i + 1..] {
                assert_ne!(a.1, b.1, "{} and {}", a.0, b.0);
            }
        }
        let errors = [
            (Error::NonFinite, "ICC_E_NON_FINITE"),
            (Error::Singular, "ICC_E_SINGULAR"),
            (Error::NotConverged, "ICC_E_NOT_CONVERGED"),
            (Error::NotStabilizable, "ICC_E_NOT_STABILIZABLE"),
            (Error::NotPositiveDefinite, "ICC_E_NOT_POSITIVE_DEFINITE"),
            (Error::BadDimensions, "ICC_E_BAD_DIMENSIONS"),
        ];
        for (e, name) in errors {
            let listed = CODES.iter().find(|c| c.0 == name).expect("listed");
            assert_eq!(error_code(e), listed.1);
            assert!(listed.1 < 0);
        }
        assert_eq!(CODES[0], ("ICC_OK", 0, "Success."));
    }

    /// A slot is empty until put, then holds the last value put.
    #[test]
    fn a_slot_holds_what_was_put_last() {
        static SLOT: Slot<[f64; 2]> = Slot::new();
        // SAFETY: one test thread uses this slot.
        unsafe {
            assert!(SLOT.get().is_none());
            assert_eq!(SLOT.put([1.0, 2.0]), ICC_OK);
            SLOT.get().expect("put")[1] = 3.0;
            assert_eq!(*SLOT.get().expect("put"), [1.0, 3.0]);
            SLOT.put([4.0, 5.0]);
            assert_eq!(*SLOT.get().expect("put"), [4.0, 5.0]);
        }
    }
}
