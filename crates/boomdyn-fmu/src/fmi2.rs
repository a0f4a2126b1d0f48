//! The FMI 2.0 Co-Simulation interface (`fmi2Functions.h`): common functions, Real variables,
//! FMU state get/set, doStep. The FMU is Co-Simulation only, declares
//! `canNotUseMemoryManagementFunctions` (it allocates on its own) and no serialization.
//!
//! The logger is the standard's variadic callback; messages go to it already formatted, as the
//! format with every `%` doubled, so that no master reads a conversion into them.

// The safety contract of every export is the FMI 2.0 standard's for that function: valid
// handles from fmi2Instantiate, arrays of the sizes passed.
#![allow(clippy::missing_safety_doc)]

use crate::instance::{Instance, Logger, Status};
use crate::{
    free_instance, free_state, get_reals, get_state, set_reals, set_state, text, with_instance,
};
use std::ffi::{c_char, c_int, c_void, CString};
use std::path::PathBuf;

type Component = *mut c_void;
type Logger2 = unsafe extern "C" fn(
    env: *mut c_void,
    instance_name: *const c_char,
    status: c_int,
    category: *const c_char,
    message: *const c_char,
    ...
);

/// `fmi2CallbackFunctions`.
#[repr(C)]
pub struct CallbackFunctions {
    logger: Option<Logger2>,
    allocate_memory: Option<unsafe extern "C" fn(usize, usize) -> *mut c_void>,
    free_memory: Option<unsafe extern "C" fn(*mut c_void)>,
    step_finished: Option<unsafe extern "C" fn(*mut c_void, c_int)>,
    component_environment: *mut c_void,
}

/// A C string of `s` with interior NULs dropped.
fn c_string(s: &str) -> CString {
    CString::new(s.replace('\0', "")).unwrap_or_default()
}

/// The importer's logger as a [`Logger`] for `instance_name`.
fn logger(functions: &CallbackFunctions, instance_name: &str) -> Logger {
    let (callback, env) = (functions.logger, functions.component_environment);
    let name = c_string(instance_name);
    Box::new(move |status, message| {
        if let Some(log) = callback {
            let category = c_string(match status {
                Status::Ok | Status::Warning => "logStatusWarning",
                _ => "logStatusError",
            });
            let message = c_string(&message.replace('%', "%%"));
            // SAFETY: the callback is the importer's logger; every string lives across the call.
            unsafe {
                log(
                    env,
                    name.as_ptr(),
                    status as c_int,
                    category.as_ptr(),
                    message.as_ptr(),
                )
            };
        }
    })
}

/// The folder of a `file:` URI (`file:///a/b`, `file://localhost/a/b`, `file:/a/b`), percent
/// escapes decoded.
pub fn uri_path(uri: &str) -> Option<PathBuf> {
    let rest = uri.strip_prefix("file:")?;
    let rest = rest
        .strip_prefix("//localhost")
        .or_else(|| rest.strip_prefix("//"))
        .unwrap_or(rest);
    if !rest.starts_with('/') {
        return None;
    }
    let bytes = rest.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'%' && i + 2 < bytes.len() {
            let hex = std::str::from_utf8(&bytes[i + 1..i + 3]).ok()?;
            out.push(u8::from_str_radix(hex, 16).ok()?);
            i += 3;
        } else {
            out.push(bytes[i]);
            i += 1;
        }
    }
    Some(PathBuf::from(String::from_utf8(out).ok()?))
}

#[no_mangle]
pub extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
    c"default".as_ptr()
}

#[no_mangle]
pub extern "C" fn fmi2GetVersion() -> *const c_char {
    c"2.0".as_ptr()
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetDebugLogging(
    c: Component,
    _logging_on: c_int,
    _n_categories: usize,
    _categories: *const *const c_char,
) -> c_int {
    // Errors are always logged; there is nothing else to log.
    with_instance(c, |_| Status::Ok)
}

#[no_mangle]
pub unsafe extern "C" fn fmi2Instantiate(
    instance_name: *const c_char,
    fmu_type: c_int,
    guid: *const c_char,
    resource_location: *const c_char,
    functions: *const CallbackFunctions,
    _visible: c_int,
    _logging_on: c_int,
) -> Component {
    let made = std::panic::catch_unwind(|| {
        let functions = functions.as_ref()?;
        let name = text(instance_name);
        let log = logger(functions, &name);
        if fmu_type != 1 {
            log(
                Status::Error,
                "this FMU supports Co-Simulation only (fmuType = fmi2CoSimulation)",
            );
            return None;
        }
        let location = text(resource_location);
        let Some(resources) = uri_path(&location) else {
            log(
                Status::Error,
                &format!("fmuResourceLocation = {location:?}: expected a file: URI"),
            );
            return None;
        };
        let failed = logger(functions, &name);
        match Instance::new(&text(guid), &resources, log) {
            Ok(instance) => Some(Box::into_raw(Box::new(instance)) as Component),
            Err(message) => {
                failed(Status::Error, &message);
                None
            }
        }
    });
    made.ok().flatten().unwrap_or(std::ptr::null_mut())
}

#[no_mangle]
pub unsafe extern "C" fn fmi2FreeInstance(c: Component) {
    free_instance(c)
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetupExperiment(
    c: Component,
    _tolerance_defined: c_int,
    _tolerance: f64,
    start_time: f64,
    stop_time_defined: c_int,
    stop_time: f64,
) -> c_int {
    // The tolerance is the parameter solver.rtol; the start and stop times are kept for
    // initialization.
    with_instance(c, |i| match i.set_start_time(start_time) {
        Status::Ok if stop_time_defined != 0 => i.set_stop_time(stop_time),
        status => status,
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2EnterInitializationMode(c: Component) -> c_int {
    with_instance(c, |i| {
        let start = i.start_time();
        i.enter_initialization(start)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2ExitInitializationMode(c: Component) -> c_int {
    with_instance(c, Instance::exit_initialization)
}

#[no_mangle]
pub unsafe extern "C" fn fmi2Terminate(c: Component) -> c_int {
    with_instance(c, Instance::terminate)
}

#[no_mangle]
pub unsafe extern "C" fn fmi2Reset(c: Component) -> c_int {
    with_instance(c, Instance::reset)
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetReal(
    c: Component,
    vr: *const u32,
    nvr: usize,
    value: *mut f64,
) -> c_int {
    get_reals(c, "fmi2GetReal", vr, nvr, value, nvr)
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetReal(
    c: Component,
    vr: *const u32,
    nvr: usize,
    value: *const f64,
) -> c_int {
    set_reals(c, "fmi2SetReal", vr, nvr, value, nvr)
}

/// The FMU has Real variables only: any other type with value references is refused.
unsafe fn no_such_type(c: Component, nvr: usize, call: &str) -> c_int {
    with_instance(c, |i| {
        if nvr == 0 {
            Status::Ok
        } else {
            i.refuse(&format!("{call}: this FMU has Real variables only"))
        }
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetInteger(
    c: Component,
    _: *const u32,
    n: usize,
    _: *mut c_int,
) -> c_int {
    no_such_type(c, n, "fmi2GetInteger")
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetBoolean(
    c: Component,
    _: *const u32,
    n: usize,
    _: *mut c_int,
) -> c_int {
    no_such_type(c, n, "fmi2GetBoolean")
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetString(
    c: Component,
    _: *const u32,
    n: usize,
    _: *mut *const c_char,
) -> c_int {
    no_such_type(c, n, "fmi2GetString")
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetInteger(
    c: Component,
    _: *const u32,
    n: usize,
    _: *const c_int,
) -> c_int {
    no_such_type(c, n, "fmi2SetInteger")
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetBoolean(
    c: Component,
    _: *const u32,
    n: usize,
    _: *const c_int,
) -> c_int {
    no_such_type(c, n, "fmi2SetBoolean")
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetString(
    c: Component,
    _: *const u32,
    n: usize,
    _: *const *const c_char,
) -> c_int {
    no_such_type(c, n, "fmi2SetString")
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetFMUstate(c: Component, state: *mut *mut c_void) -> c_int {
    get_state(c, state)
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetFMUstate(c: Component, state: *mut c_void) -> c_int {
    set_state(c, state)
}

#[no_mangle]
pub unsafe extern "C" fn fmi2FreeFMUstate(c: Component, state: *mut *mut c_void) -> c_int {
    free_state(c, state)
}

/// A function the FMU declares it does not provide.
unsafe fn unsupported(c: Component, call: &str) -> c_int {
    with_instance(c, |i| {
        i.refuse(&format!(
            "{call} is not supported by this FMU (see its model description)"
        ))
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SerializedFMUstateSize(
    c: Component,
    _: *mut c_void,
    _: *mut usize,
) -> c_int {
    unsupported(c, "fmi2SerializedFMUstateSize")
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SerializeFMUstate(
    c: Component,
    _: *mut c_void,
    _: *mut c_char,
    _: usize,
) -> c_int {
    unsupported(c, "fmi2SerializeFMUstate")
}

#[no_mangle]
pub unsafe extern "C" fn fmi2DeSerializeFMUstate(
    c: Component,
    _: *const c_char,
    _: usize,
    _: *mut *mut c_void,
) -> c_int {
    unsupported(c, "fmi2DeSerializeFMUstate")
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetDirectionalDerivative(
    c: Component,
    _: *const u32,
    _: usize,
    _: *const u32,
    _: usize,
    _: *const f64,
    _: *mut f64,
) -> c_int {
    unsupported(c, "fmi2GetDirectionalDerivative")
}

#[no_mangle]
pub unsafe extern "C" fn fmi2SetRealInputDerivatives(
    c: Component,
    _: *const u32,
    _: usize,
    _: *const c_int,
    _: *const f64,
) -> c_int {
    unsupported(c, "fmi2SetRealInputDerivatives")
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetRealOutputDerivatives(
    c: Component,
    _: *const u32,
    _: usize,
    _: *const c_int,
    _: *mut f64,
) -> c_int {
    unsupported(c, "fmi2GetRealOutputDerivatives")
}

#[no_mangle]
pub unsafe extern "C" fn fmi2DoStep(
    c: Component,
    current_communication_point: f64,
    communication_step_size: f64,
    _no_set_fmu_state_prior_to_current_point: c_int,
) -> c_int {
    with_instance(c, |i| {
        i.do_step(current_communication_point, communication_step_size)
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2CancelStep(c: Component) -> c_int {
    // doStep never returns fmi2Pending, so there is nothing to cancel.
    unsupported(c, "fmi2CancelStep")
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetStatus(c: Component, _: c_int, _: *mut c_int) -> c_int {
    unsupported(c, "fmi2GetStatus")
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetRealStatus(c: Component, kind: c_int, value: *mut f64) -> c_int {
    // fmi2LastSuccessfulTime (2): the time reached.
    with_instance(c, |i| match (kind, value.as_mut()) {
        (2, Some(v)) => {
            *v = i.time();
            Status::Ok
        }
        _ => i.refuse("fmi2GetRealStatus: only fmi2LastSuccessfulTime is provided"),
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetIntegerStatus(c: Component, _: c_int, _: *mut c_int) -> c_int {
    unsupported(c, "fmi2GetIntegerStatus")
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetBooleanStatus(
    c: Component,
    kind: c_int,
    value: *mut c_int,
) -> c_int {
    // fmi2Terminated (3): never.
    with_instance(c, |i| match (kind, value.as_mut()) {
        (3, Some(v)) => {
            *v = 0;
            Status::Ok
        }
        _ => i.refuse("fmi2GetBooleanStatus: only fmi2Terminated is provided"),
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi2GetStringStatus(
    c: Component,
    _: c_int,
    _: *mut *const c_char,
) -> c_int {
    unsupported(c, "fmi2GetStringStatus")
}
