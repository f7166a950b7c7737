//! The C interface (`include/evoctf.h` is generated from this module by
//! cbindgen; `tests/header.rs` keeps the two equal).
//!
//! Every function returns an [`EvoctfStatus`]; on failure the message of the
//! last error on the calling thread is [`evoctf_last_error`]. Nothing here
//! aborts or unwinds into C: null pointers, lengths that do not match, text
//! that is not UTF-8 or not a genome, non-finite readings are all errors,
//! and a panic (a bug) is caught and returned as
//! [`EvoctfStatus::EVOCTF_STATUS_INTERNAL`].
//!
//! A controller is owned by the caller from a successful `*_from_*` call to
//! [`evoctf_controller_free`], and may be used by one thread at a time.

#![allow(unsafe_code)]

use crate::{Controller, Error};
use std::cell::RefCell;
use std::ffi::{CString, c_char};
use std::panic::{AssertUnwindSafe, catch_unwind};

/// What a call did. `EVOCTF_STATUS_OK` is 0; every other value is a failure
/// whose message is [`evoctf_last_error`].
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[allow(non_camel_case_types)]
pub enum EvoctfStatus {
    EVOCTF_STATUS_OK = 0,
    /// A pointer argument was NULL.
    EVOCTF_STATUS_NULL_ARGUMENT = 1,
    /// The genome text is not UTF-8 or not a valid `evoctf-genome/1` document.
    EVOCTF_STATUS_INVALID_JSON = 2,
    /// The bytes are not a valid compact genome.
    EVOCTF_STATUS_INVALID_COMPACT = 3,
    /// The number of inputs or outputs does not match the controller.
    EVOCTF_STATUS_WRONG_LENGTH = 4,
    /// An input is NaN or infinite.
    EVOCTF_STATUS_NOT_FINITE = 5,
    /// A bug in evoctf (a caught panic); the message says where.
    EVOCTF_STATUS_INTERNAL = 6,
}

use EvoctfStatus::*;

/// An evolved controller with its state (opaque to C).
#[derive(Debug)]
pub struct EvoctfController(Controller);

thread_local! {
    static LAST_ERROR: RefCell<CString> = RefCell::new(CString::default());
}

fn fail(status: EvoctfStatus, message: impl Into<String>) -> EvoctfStatus {
    // A message never holds NUL: replace any so the C string stays whole.
    let text = message.into().replace('\0', "\\0");
    let c = CString::new(text).unwrap_or_default();
    LAST_ERROR.with(|e| *e.borrow_mut() = c);
    status
}

fn status_of(e: &Error) -> EvoctfStatus {
    match e {
        Error::Json(_) => EVOCTF_STATUS_INVALID_JSON,
        Error::Compact(_) => EVOCTF_STATUS_INVALID_COMPACT,
        Error::Step(neural::StepError::NotFinite { .. }) => EVOCTF_STATUS_NOT_FINITE,
        Error::Step(_) => EVOCTF_STATUS_WRONG_LENGTH,
    }
}

/// Runs `f`, turning an error into its status and message and a panic into
/// `EVOCTF_STATUS_INTERNAL`.
fn guard(f: impl FnOnce() -> Result<(), EvoctfStatus>) -> EvoctfStatus {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(())) => EVOCTF_STATUS_OK,
        Ok(Err(status)) => status,
        Err(panic) => {
            let what = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            fail(
                EVOCTF_STATUS_INTERNAL,
                format!("internal error (a bug in evoctf, please report it): {what}"),
            )
        }
    }
}

fn loaded(r: Result<Controller, Error>) -> Result<Box<EvoctfController>, EvoctfStatus> {
    r.map(|c| Box::new(EvoctfController(c)))
        .map_err(|e| fail(status_of(&e), e.to_string()))
}

/// # Safety
/// `data` must be NULL or point to `len` readable bytes.
unsafe fn bytes<'a>(data: *const u8, len: usize, what: &str) -> Result<&'a [u8], EvoctfStatus> {
    if data.is_null() {
        if len == 0 {
            return Ok(&[]);
        }
        return Err(fail(
            EVOCTF_STATUS_NULL_ARGUMENT,
            format!("{what} is NULL (with length {len})"),
        ));
    }
    // SAFETY: non-null, and the caller promises `len` readable bytes.
    Ok(unsafe { std::slice::from_raw_parts(data, len) })
}

/// # Safety
/// `out` must be NULL or valid for one write of a pointer.
unsafe fn store(
    out: *mut *mut EvoctfController,
    load: impl FnOnce() -> Result<Box<EvoctfController>, EvoctfStatus>,
) -> Result<(), EvoctfStatus> {
    if out.is_null() {
        return Err(fail(EVOCTF_STATUS_NULL_ARGUMENT, "out is NULL"));
    }
    // SAFETY: non-null, and the caller promises it is writable. It is
    // cleared first so a failure never leaves a stale pointer behind.
    unsafe { out.write(std::ptr::null_mut()) };
    let controller = load()?;
    // SAFETY: as above.
    unsafe { out.write(Box::into_raw(controller)) };
    Ok(())
}

/// Loads a controller from an `evoctf-genome/1` document: `len` bytes of
/// UTF-8 at `json` (no terminating NUL needed). On success `*out` is the
/// new controller (free it with [`evoctf_controller_free`]); on failure
/// `*out` is NULL.
///
/// # Safety
/// `json` must point to `len` readable bytes; `out` must be writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn evoctf_controller_from_json(
    json: *const c_char,
    len: usize,
    out: *mut *mut EvoctfController,
) -> EvoctfStatus {
    guard(|| {
        // SAFETY: the caller's promises are this function's.
        unsafe {
            store(out, || {
                let text = bytes(json.cast(), len, "json")?;
                let text = std::str::from_utf8(text).map_err(|e| {
                    fail(
                        EVOCTF_STATUS_INVALID_JSON,
                        format!("genome JSON: not UTF-8 ({e})"),
                    )
                })?;
                loaded(Controller::from_json(text))
            })
        }
    })
}

/// Loads a controller from a genome's compact form (`champion.bin`): `len`
/// bytes at `data`. Otherwise as [`evoctf_controller_from_json`].
///
/// # Safety
/// `data` must point to `len` readable bytes; `out` must be writable.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn evoctf_controller_from_compact(
    data: *const u8,
    len: usize,
    out: *mut *mut EvoctfController,
) -> EvoctfStatus {
    guard(|| {
        // SAFETY: the caller's promises are this function's.
        unsafe {
            store(out, || {
                loaded(Controller::from_compact(bytes(data, len, "data")?))
            })
        }
    })
}

/// # Safety
/// `c` must be NULL or a live controller.
unsafe fn controller<'a>(c: *mut EvoctfController) -> Result<&'a mut Controller, EvoctfStatus> {
    // SAFETY: the caller promises a live controller or NULL, used by one
    // thread at a time.
    unsafe { c.as_mut() }
        .map(|c| &mut c.0)
        .ok_or_else(|| fail(EVOCTF_STATUS_NULL_ARGUMENT, "controller is NULL"))
}

/// How many sensor readings a step takes (150 for the paper's robots); 0
/// for NULL.
///
/// # Safety
/// `c` must be NULL or a live controller.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn evoctf_controller_inputs(c: *const EvoctfController) -> usize {
    // SAFETY: the caller promises a live controller or NULL.
    unsafe { c.as_ref() }.map_or(0, |c| c.0.inputs())
}

/// How many values a step writes (2: left and right wheel); 0 for NULL.
///
/// # Safety
/// `c` must be NULL or a live controller.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn evoctf_controller_outputs(c: *const EvoctfController) -> usize {
    // SAFETY: the caller promises a live controller or NULL.
    unsafe { c.as_ref() }.map_or(0, |c| c.0.outputs())
}

/// The engine the controller runs on (docs/MODEL.md §7): the one its
/// champion's run computed it with, as the compact form or the JSON's
/// `meta.engine` says (1 where it says none); 0 for NULL. A champion must run on its own engine to act as it
/// did in the simulator.
///
/// # Safety
/// `c` must be NULL or a live controller.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn evoctf_controller_engine(c: *const EvoctfController) -> u32 {
    // SAFETY: the caller promises a live controller or NULL.
    unsafe { c.as_ref() }.map_or(0, |c| c.0.engine().number())
}

/// Bytes of memory the controller holds (its network and its state); 0 for
/// NULL.
///
/// # Safety
/// `c` must be NULL or a live controller.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn evoctf_controller_memory(c: *const EvoctfController) -> usize {
    // SAFETY: the caller promises a live controller or NULL.
    unsafe { c.as_ref() }.map_or(0, |c| c.0.memory_bytes())
}

/// One control step: `n_inputs` readings at `inputs` (in the layout of
/// docs/MODEL.md §3, each in [0, 1]), the `n_outputs` outputs written to
/// `outputs` (left wheel, right wheel). On failure `outputs` is untouched
/// and the controller's state is unchanged.
///
/// # Safety
/// `c` must be a live controller, `inputs` readable for `n_inputs` doubles,
/// `outputs` writable for `n_outputs` doubles.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn evoctf_controller_step(
    c: *mut EvoctfController,
    inputs: *const f64,
    n_inputs: usize,
    outputs: *mut f64,
    n_outputs: usize,
) -> EvoctfStatus {
    // SAFETY: the caller's promises are this function's.
    unsafe { step_with(c, inputs, n_inputs, outputs, n_outputs, Controller::step) }
}

/// As [`evoctf_controller_step`], with `float` readings (widened to
/// `double` exactly as the simulator does).
///
/// # Safety
/// As [`evoctf_controller_step`], `inputs` readable for `n_inputs` floats.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn evoctf_controller_step_f32(
    c: *mut EvoctfController,
    inputs: *const f32,
    n_inputs: usize,
    outputs: *mut f64,
    n_outputs: usize,
) -> EvoctfStatus {
    // SAFETY: the caller's promises are this function's.
    unsafe {
        step_with(
            c,
            inputs,
            n_inputs,
            outputs,
            n_outputs,
            Controller::step_f32,
        )
    }
}

/// A step of [`Controller`] on inputs of `T`.
type Step<T> = fn(&mut Controller, &[T], &mut [f64]) -> Result<(), Error>;

/// One step through `step`, the arguments checked.
///
/// # Safety
/// As [`evoctf_controller_step`], with `inputs` of `T`.
unsafe fn step_with<T>(
    c: *mut EvoctfController,
    inputs: *const T,
    n_inputs: usize,
    outputs: *mut f64,
    n_outputs: usize,
    step: Step<T>,
) -> EvoctfStatus {
    guard(|| {
        // SAFETY: the caller's promises are this function's.
        let (c, inputs, outputs) = unsafe {
            (
                controller(c)?,
                slice(inputs, n_inputs, "inputs")?,
                slice_mut(outputs, n_outputs, "outputs")?,
            )
        };
        step(c, inputs, outputs).map_err(|e| fail(status_of(&e), e.to_string()))
    })
}

/// # Safety
/// `p` must be NULL or readable for `n` values.
unsafe fn slice<'a, T>(p: *const T, n: usize, what: &str) -> Result<&'a [T], EvoctfStatus> {
    if p.is_null() {
        return Err(fail(EVOCTF_STATUS_NULL_ARGUMENT, format!("{what} is NULL")));
    }
    // SAFETY: non-null, and the caller promises `n` readable values.
    Ok(unsafe { std::slice::from_raw_parts(p, n) })
}

/// # Safety
/// `p` must be NULL or writable for `n` values.
unsafe fn slice_mut<'a, T>(p: *mut T, n: usize, what: &str) -> Result<&'a mut [T], EvoctfStatus> {
    if p.is_null() {
        return Err(fail(EVOCTF_STATUS_NULL_ARGUMENT, format!("{what} is NULL")));
    }
    // SAFETY: non-null, and the caller promises `n` writable values.
    Ok(unsafe { std::slice::from_raw_parts_mut(p, n) })
}

/// Back to the state at the start of a game (all zeros).
///
/// # Safety
/// `c` must be NULL or a live controller.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn evoctf_controller_reset(c: *mut EvoctfController) -> EvoctfStatus {
    guard(|| {
        // SAFETY: the caller promises a live controller or NULL.
        unsafe { controller(c) }?.reset();
        Ok(())
    })
}

/// Frees a controller. NULL is ignored.
///
/// # Safety
/// `c` must be NULL or a controller from this library not freed before.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn evoctf_controller_free(c: *mut EvoctfController) {
    if !c.is_null() {
        // SAFETY: it came from `Box::into_raw` in `store` and is freed once.
        drop(unsafe { Box::from_raw(c) });
    }
}

/// The message of the last failed call on this thread ("" if none), valid
/// until the next call into this library on the same thread.
#[unsafe(no_mangle)]
pub extern "C" fn evoctf_last_error() -> *const c_char {
    LAST_ERROR.with(|e| e.borrow().as_ptr())
}

/// The version of this library (the evoctf release), a static string.
#[unsafe(no_mangle)]
pub extern "C" fn evoctf_version() -> *const c_char {
    concat!(env!("CARGO_PKG_VERSION"), "\0").as_ptr().cast()
}

// The tests call the interface as C would; every argument is NULL or valid,
// which each test says once instead of at every call.
#[cfg(test)]
#[allow(clippy::undocumented_unsafe_blocks)]
mod tests {
    use super::*;
    use std::ffi::CStr;
    use std::ptr::{null, null_mut};

    fn last_error() -> String {
        // SAFETY: the library's own NUL-terminated message.
        unsafe { CStr::from_ptr(evoctf_last_error()) }
            .to_string_lossy()
            .into_owned()
    }

    #[test]
    fn bad_arguments_are_codes_with_messages_never_crashes() {
        let mut c = null_mut();
        // SAFETY (of every call below): the arguments are NULL or valid.
        let s = unsafe { evoctf_controller_from_json(null(), 5, &mut c) };
        assert_eq!(s, EVOCTF_STATUS_NULL_ARGUMENT);
        assert_eq!(last_error(), "json is NULL (with length 5)");
        let s = unsafe { evoctf_controller_from_json(c"{}".as_ptr(), 2, null_mut()) };
        assert_eq!(s, EVOCTF_STATUS_NULL_ARGUMENT);
        assert_eq!(last_error(), "out is NULL");
        let bad = [0xffu8, 0xfe];
        let s = unsafe { evoctf_controller_from_json(bad.as_ptr().cast(), 2, &mut c) };
        assert_eq!(s, EVOCTF_STATUS_INVALID_JSON);
        assert!(last_error().contains("not UTF-8"), "{}", last_error());
        assert!(c.is_null());
        let s = unsafe { evoctf_controller_from_json(c"[1,".as_ptr(), 3, &mut c) };
        assert_eq!(s, EVOCTF_STATUS_INVALID_JSON);
        assert!(
            last_error().starts_with("genome JSON: "),
            "{}",
            last_error()
        );
        let s = unsafe { evoctf_controller_from_compact(bad.as_ptr(), 2, &mut c) };
        assert_eq!(s, EVOCTF_STATUS_INVALID_COMPACT);
        let s = unsafe { evoctf_controller_from_compact(null(), 0, &mut c) };
        assert_eq!(s, EVOCTF_STATUS_INVALID_COMPACT, "{}", last_error());
        let mut out = [0.0; 2];
        let s = unsafe { evoctf_controller_step(null_mut(), null(), 0, out.as_mut_ptr(), 2) };
        assert_eq!(s, EVOCTF_STATUS_NULL_ARGUMENT);
        assert_eq!(last_error(), "controller is NULL");
        assert_eq!(
            unsafe { evoctf_controller_reset(null_mut()) },
            EVOCTF_STATUS_NULL_ARGUMENT
        );
        assert_eq!(unsafe { evoctf_controller_inputs(null()) }, 0);
        assert_eq!(unsafe { evoctf_controller_engine(null()) }, 0);
        unsafe { evoctf_controller_free(null_mut()) };
    }

    /// A compact champion of engine 2 loads as an engine-2 controller, and
    /// C is told so; a JSON genome runs on engine 1.
    #[test]
    fn a_controller_says_its_engine() {
        let genome = neural::Genome::new(
            1,
            1,
            vec![
                neural::Neuron::INPUT,
                neural::Neuron::new(neural::Kind::Sigmoid, 1),
            ],
            vec![1],
            vec![vec![0.5, 0.0, 0.1]],
        )
        .unwrap();
        for (bytes, want) in [
            (proto::champion_to_compact(&genome, neural::Engine::V2), 2),
            (proto::champion_to_compact(&genome, neural::Engine::V1), 1),
        ] {
            let mut c = null_mut();
            let s = unsafe { evoctf_controller_from_compact(bytes.as_ptr(), bytes.len(), &mut c) };
            assert_eq!(s, EVOCTF_STATUS_OK, "{}", last_error());
            assert_eq!(unsafe { evoctf_controller_engine(c) }, want);
            unsafe { evoctf_controller_free(c) };
        }
        let text = genome.to_json();
        let mut c = null_mut();
        let s = unsafe { evoctf_controller_from_json(text.as_ptr().cast(), text.len(), &mut c) };
        assert_eq!(s, EVOCTF_STATUS_OK);
        assert_eq!(unsafe { evoctf_controller_engine(c) }, 1);
        unsafe { evoctf_controller_free(c) };
    }

    #[test]
    fn a_controller_loads_steps_and_refuses_wrong_lengths() {
        let text = neural::Genome::new(
            2,
            1,
            vec![
                neural::Neuron::INPUT,
                neural::Neuron::INPUT,
                neural::Neuron::new(neural::Kind::Sigmoid, 1),
            ],
            vec![2],
            vec![vec![1.0, -1.0, 0.0, 0.5]],
        )
        .unwrap()
        .to_json();
        let mut c = null_mut();
        // SAFETY (of every call below): the arguments are valid.
        let s = unsafe { evoctf_controller_from_json(text.as_ptr().cast(), text.len(), &mut c) };
        assert_eq!(s, EVOCTF_STATUS_OK, "{}", last_error());
        assert_eq!(unsafe { evoctf_controller_inputs(c) }, 2);
        assert_eq!(unsafe { evoctf_controller_outputs(c) }, 1);
        assert!(unsafe { evoctf_controller_memory(c) } > 0);
        let mut out = [7.0];
        let x = [0.25, 0.75];
        let s = unsafe { evoctf_controller_step(c, x.as_ptr(), 1, out.as_mut_ptr(), 1) };
        assert_eq!(s, EVOCTF_STATUS_WRONG_LENGTH);
        assert_eq!(last_error(), "step: expected 2 inputs, found 1");
        assert_eq!(out, [7.0]);
        let nan = [f64::NAN, 0.0];
        let s = unsafe { evoctf_controller_step(c, nan.as_ptr(), 2, out.as_mut_ptr(), 1) };
        assert_eq!(s, EVOCTF_STATUS_NOT_FINITE);
        let s = unsafe { evoctf_controller_step(c, x.as_ptr(), 2, out.as_mut_ptr(), 1) };
        assert_eq!(s, EVOCTF_STATUS_OK);
        assert_eq!(out[0], 1.0 / (1.0 + (-(0.25 - 0.75 + 0.5f64)).exp()));
        let xf = [0.25f32, 0.75];
        let mut again = [0.0];
        assert_eq!(unsafe { evoctf_controller_reset(c) }, EVOCTF_STATUS_OK);
        let s = unsafe { evoctf_controller_step_f32(c, xf.as_ptr(), 2, again.as_mut_ptr(), 1) };
        assert_eq!(s, EVOCTF_STATUS_OK);
        assert_eq!(again, out);
        unsafe { evoctf_controller_free(c) };
    }
}
