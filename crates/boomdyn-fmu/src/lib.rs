//! boomdyn as a Functional Mock-up Unit: the flexible arm with its drives as a Co-Simulation
//! FMU for FMI 2.0 and FMI 3.0.
//!
//! The shared library exports the `fmi2*` functions ([`fmi2`]) and the `fmi3*` functions
//! ([`fmi3`]), both on the same [`instance::Instance`]; `boomdyn fmu` writes the FMU around it:
//! `modelDescription.xml` from [`description`], the library under the name of the model
//! identifier, and the scenario as `resources/scenario.toml`, read at instantiation.
//!
//! The signatures follow the standard's headers (`fmi2FunctionTypes.h`, `fmi2TypesPlatform.h`,
//! `fmi3FunctionTypes.h`, `fmi3PlatformTypes.h`). Every export catches panics, so that none
//! crosses the C boundary: a panic becomes an `Error` status with its message logged.
//! Functions of Model Exchange, Scheduled Execution, clocks and the types other than Float64
//! are not supported: the FMU declares none of them, and those that exist in the Co-Simulation
//! interface return `Error` with a message.

pub mod description;
pub mod fmi2;
pub mod fmi3;
pub mod instance;

use instance::{Instance, Status};
use std::ffi::{c_char, c_void, CStr};
use std::panic::{catch_unwind, AssertUnwindSafe};

/// The text of a C string, lossy; empty for a null pointer.
///
/// # Safety
/// `s` is null or a NUL-terminated string.
unsafe fn text(s: *const c_char) -> String {
    if s.is_null() {
        String::new()
    } else {
        CStr::from_ptr(s).to_string_lossy().into_owned()
    }
}

/// The message of a caught panic.
fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic without a message".into())
}

/// Run `f` on the instance behind the handle `c`, catching panics: a null handle or a panic
/// gives [`Status::Error`] (the panic logged, the instance in its error state).
///
/// # Safety
/// `c` is null or a handle returned by an instantiate function and not freed.
unsafe fn with_instance(c: *mut c_void, f: impl FnOnce(&mut Instance) -> Status) -> i32 {
    let Some(instance) = (c as *mut Instance).as_mut() else {
        return Status::Error as i32;
    };
    match catch_unwind(AssertUnwindSafe(|| f(&mut *instance))) {
        Ok(status) => status as i32,
        Err(payload) => {
            let message = format!("internal error: {}", panic_message(&*payload));
            let _ = catch_unwind(AssertUnwindSafe(|| instance.fail(&message)));
            Status::Error as i32
        }
    }
}

/// The `n` value references and the values to fill; empty for n = 0 (the pointers may then be
/// null), `None` when n > 0 and a pointer is null.
///
/// # Safety
/// For n > 0 non-null pointers point to at least n elements.
unsafe fn values_out<'a, T>(
    vr: *const u32,
    values: *mut T,
    n: usize,
) -> Option<(&'a [u32], &'a mut [T])> {
    if n == 0 {
        Some((&[], &mut []))
    } else if vr.is_null() || values.is_null() {
        None
    } else {
        Some((
            std::slice::from_raw_parts(vr, n),
            std::slice::from_raw_parts_mut(values, n),
        ))
    }
}

/// The `n` value references and the values given (read only); as [`values_out`].
///
/// # Safety
/// For n > 0 non-null pointers point to at least n elements.
unsafe fn values_in<'a, T>(
    vr: *const u32,
    values: *const T,
    n: usize,
) -> Option<(&'a [u32], &'a [T])> {
    if n == 0 {
        Some((&[], &[]))
    } else if vr.is_null() || values.is_null() {
        None
    } else {
        Some((
            std::slice::from_raw_parts(vr, n),
            std::slice::from_raw_parts(values, n),
        ))
    }
}

/// Why a get or set call `call` with these counts and arrays is refused.
fn refusal(call: &str, n_vr: usize, n_values: usize) -> String {
    if n_values != n_vr {
        format!("{call}: {n_values} values for {n_vr} value references: this FMU has no array variables")
    } else {
        format!("{call}: a null array of value references or values with a non-zero count")
    }
}

/// `fmi2GetReal` / `fmi3GetFloat64`: the values of `n_vr` value references into `values`
/// (`n_values` long, which FMI 2 passes equal). A null array with a non-zero count or counts that
/// differ (there are no array variables) are refused, not ignored; a shorter values array is
/// never read as `n_vr` long.
///
/// # Safety
/// As for [`with_instance`]; non-null arrays hold their counts.
unsafe fn get_reals(
    c: *mut c_void,
    call: &str,
    vr: *const u32,
    n_vr: usize,
    values: *mut f64,
    n_values: usize,
) -> i32 {
    let arrays = (n_values == n_vr)
        .then(|| values_out(vr, values, n_vr))
        .flatten();
    with_instance(c, |i| match arrays {
        Some((vr, values)) => i.get(vr, values),
        None => i.refuse(&refusal(call, n_vr, n_values)),
    })
}

/// `fmi2SetReal` / `fmi3SetFloat64`: as [`get_reals`], setting.
///
/// # Safety
/// As for [`with_instance`]; non-null arrays hold their counts.
unsafe fn set_reals(
    c: *mut c_void,
    call: &str,
    vr: *const u32,
    n_vr: usize,
    values: *const f64,
    n_values: usize,
) -> i32 {
    let arrays = (n_values == n_vr)
        .then(|| values_in(vr, values, n_vr))
        .flatten();
    with_instance(c, |i| match arrays {
        Some((vr, values)) => i.set(vr, values),
        None => i.refuse(&refusal(call, n_vr, n_values)),
    })
}

/// Free an instance made by an instantiate function, catching panics.
///
/// # Safety
/// `c` is null or a handle returned by an instantiate function and not freed.
unsafe fn free_instance(c: *mut c_void) {
    if !c.is_null() {
        let _ = catch_unwind(AssertUnwindSafe(|| drop(Box::from_raw(c as *mut Instance))));
    }
}

/// Save the state of the instance into `*state` (a new box, or the one already there).
///
/// # Safety
/// `c` as for [`with_instance`]; `state` is null or points to null or to a state of this FMU.
unsafe fn get_state(c: *mut c_void, state: *mut *mut c_void) -> i32 {
    with_instance(c, |i| {
        if state.is_null() {
            return i.fail("getFMUState: the pointer to the state is null");
        }
        match i.save() {
            Ok(snapshot) => {
                let existing = *state as *mut instance::Snapshot;
                match existing.as_mut() {
                    Some(old) => *old = snapshot,
                    None => *state = Box::into_raw(Box::new(snapshot)) as *mut c_void,
                }
                Status::Ok
            }
            Err(status) => status,
        }
    })
}

/// Restore the state `state` saved by [`get_state`].
///
/// # Safety
/// `c` as for [`with_instance`]; `state` is null or a state of this FMU not freed.
unsafe fn set_state(c: *mut c_void, state: *mut c_void) -> i32 {
    with_instance(c, |i| match (state as *const instance::Snapshot).as_ref() {
        Some(snapshot) => i.restore(snapshot),
        None => i.fail("setFMUState: the state is null"),
    })
}

/// Free the state `*state` and set it to null.
///
/// # Safety
/// `state` is null or points to null or to a state of this FMU not freed.
unsafe fn free_state(c: *mut c_void, state: *mut *mut c_void) -> i32 {
    with_instance(c, |_| {
        if !state.is_null() && !(*state).is_null() {
            drop(Box::from_raw(*state as *mut instance::Snapshot));
            *state = std::ptr::null_mut();
        }
        Status::Ok
    })
}
