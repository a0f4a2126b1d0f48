//! The FMI 3.0 Co-Simulation interface (`fmi3Functions.h`): Float64 variables, FMU state
//! get/set, doStep without event mode, intermediate update or early return. Every function of
//! the header is exported (importers such as fmpy resolve them all when they load the library);
//! those this FMU does not declare return `fmi3Error` with a message, the getters and setters
//! of other types `fmi3OK` for no value references.

// The safety contract of every export is the FMI 3.0 standard's for that function: valid
// instances from fmi3InstantiateCoSimulation, arrays of the sizes passed.
#![allow(clippy::missing_safety_doc)]

use crate::instance::{Instance, Logger, Status};
use crate::{
    free_instance, free_state, get_reals, get_state, set_reals, set_state, text, with_instance,
};
use std::ffi::{c_char, c_int, c_void, CString};
use std::path::PathBuf;

type Fmi3Instance = *mut c_void;
type LogMessage = unsafe extern "C" fn(
    env: *mut c_void,
    status: c_int,
    category: *const c_char,
    message: *const c_char,
);

/// A C string of `s` with interior NULs dropped.
fn c_string(s: &str) -> CString {
    CString::new(s.replace('\0', "")).unwrap_or_default()
}

fn logger(callback: Option<LogMessage>, env: *mut c_void) -> Logger {
    Box::new(move |status, message| {
        if let Some(log) = callback {
            let category = c_string(match status {
                Status::Ok | Status::Warning => "logStatusWarning",
                _ => "logStatusError",
            });
            let message = c_string(message);
            // SAFETY: the importer's callback; both strings live across the call.
            unsafe { log(env, status as c_int, category.as_ptr(), message.as_ptr()) };
        }
    })
}

#[no_mangle]
pub extern "C" fn fmi3GetVersion() -> *const c_char {
    c"3.0".as_ptr()
}

#[no_mangle]
pub unsafe extern "C" fn fmi3SetDebugLogging(
    instance: Fmi3Instance,
    _logging_on: bool,
    _n_categories: usize,
    _categories: *const *const c_char,
) -> c_int {
    // Errors are always logged; there is nothing else to log.
    with_instance(instance, |_| Status::Ok)
}

#[no_mangle]
pub unsafe extern "C" fn fmi3InstantiateModelExchange(
    _name: *const c_char,
    _token: *const c_char,
    _resource_path: *const c_char,
    _visible: bool,
    _logging_on: bool,
    env: *mut c_void,
    log_message: Option<LogMessage>,
) -> Fmi3Instance {
    logger(log_message, env)(Status::Error, "this FMU supports Co-Simulation only");
    std::ptr::null_mut()
}

#[no_mangle]
pub unsafe extern "C" fn fmi3InstantiateCoSimulation(
    _instance_name: *const c_char,
    token: *const c_char,
    resource_path: *const c_char,
    _visible: bool,
    _logging_on: bool,
    event_mode_used: bool,
    _early_return_allowed: bool,
    _required_intermediate_variables: *const u32,
    _n_required_intermediate_variables: usize,
    env: *mut c_void,
    log_message: Option<LogMessage>,
    _intermediate_update: *mut c_void,
) -> Fmi3Instance {
    let made = std::panic::catch_unwind(|| {
        let log = logger(log_message, env);
        if event_mode_used {
            log(Status::Error, "eventModeUsed: this FMU has no event mode");
            return None;
        }
        if resource_path.is_null() {
            log(
                Status::Error,
                "resourcePath is null: the FMU reads its scenario there",
            );
            return None;
        }
        let resources = PathBuf::from(text(resource_path));
        match Instance::new(&text(token), &resources, logger(log_message, env)) {
            Ok(instance) => Some(Box::into_raw(Box::new(instance)) as Fmi3Instance),
            Err(message) => {
                log(Status::Error, &message);
                None
            }
        }
    });
    made.ok().flatten().unwrap_or(std::ptr::null_mut())
}

#[no_mangle]
pub unsafe extern "C" fn fmi3InstantiateScheduledExecution(
    _name: *const c_char,
    _token: *const c_char,
    _resource_path: *const c_char,
    _visible: bool,
    _logging_on: bool,
    env: *mut c_void,
    log_message: Option<LogMessage>,
    _clock_update: *mut c_void,
    _lock_preemption: *mut c_void,
    _unlock_preemption: *mut c_void,
) -> Fmi3Instance {
    logger(log_message, env)(Status::Error, "this FMU supports Co-Simulation only");
    std::ptr::null_mut()
}

#[no_mangle]
pub unsafe extern "C" fn fmi3FreeInstance(instance: Fmi3Instance) {
    free_instance(instance)
}

#[no_mangle]
pub unsafe extern "C" fn fmi3EnterInitializationMode(
    instance: Fmi3Instance,
    _tolerance_defined: bool,
    _tolerance: f64,
    start_time: f64,
    stop_time_defined: bool,
    stop_time: f64,
) -> c_int {
    // The tolerance is the parameter solver.rtol.
    with_instance(instance, |i| match i.enter_initialization(start_time) {
        Status::Ok if stop_time_defined => i.set_stop_time(stop_time),
        status => status,
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi3ExitInitializationMode(instance: Fmi3Instance) -> c_int {
    with_instance(instance, Instance::exit_initialization)
}

#[no_mangle]
pub unsafe extern "C" fn fmi3EnterStepMode(instance: Fmi3Instance) -> c_int {
    // Without event mode the instance is in step mode after initialization already.
    with_instance(instance, |_| Status::Ok)
}

#[no_mangle]
pub unsafe extern "C" fn fmi3Terminate(instance: Fmi3Instance) -> c_int {
    with_instance(instance, Instance::terminate)
}

#[no_mangle]
pub unsafe extern "C" fn fmi3Reset(instance: Fmi3Instance) -> c_int {
    with_instance(instance, Instance::reset)
}

#[no_mangle]
pub unsafe extern "C" fn fmi3GetFloat64(
    instance: Fmi3Instance,
    vr: *const u32,
    n_vr: usize,
    values: *mut f64,
    n_values: usize,
) -> c_int {
    get_reals(instance, "fmi3GetFloat64", vr, n_vr, values, n_values)
}

#[no_mangle]
pub unsafe extern "C" fn fmi3SetFloat64(
    instance: Fmi3Instance,
    vr: *const u32,
    n_vr: usize,
    values: *const f64,
    n_values: usize,
) -> c_int {
    set_reals(instance, "fmi3SetFloat64", vr, n_vr, values, n_values)
}

#[no_mangle]
pub unsafe extern "C" fn fmi3DoStep(
    instance: Fmi3Instance,
    current_communication_point: f64,
    communication_step_size: f64,
    _no_set_fmu_state_prior_to_current_point: bool,
    event_handling_needed: *mut bool,
    terminate_simulation: *mut bool,
    early_return: *mut bool,
    last_successful_time: *mut f64,
) -> c_int {
    with_instance(instance, |i| {
        let status = i.do_step(current_communication_point, communication_step_size);
        for flag in [event_handling_needed, terminate_simulation, early_return] {
            if let Some(f) = flag.as_mut() {
                *f = false;
            }
        }
        if let Some(t) = last_successful_time.as_mut() {
            *t = i.time();
        }
        status
    })
}

#[no_mangle]
pub unsafe extern "C" fn fmi3GetFMUState(instance: Fmi3Instance, state: *mut *mut c_void) -> c_int {
    get_state(instance, state)
}

#[no_mangle]
pub unsafe extern "C" fn fmi3SetFMUState(instance: Fmi3Instance, state: *mut c_void) -> c_int {
    set_state(instance, state)
}

#[no_mangle]
pub unsafe extern "C" fn fmi3FreeFMUState(
    instance: Fmi3Instance,
    state: *mut *mut c_void,
) -> c_int {
    free_state(instance, state)
}

/// Getters and setters of the types this FMU has no variables of: fine for no value
/// references, refused otherwise.
macro_rules! no_such_type {
    ($($name:ident($values:ty $(, $extra:ty)?);)*) => {$(
        #[no_mangle]
        pub unsafe extern "C" fn $name(
            instance: Fmi3Instance,
            _vr: *const u32,
            n_vr: usize,
            $(_extra: $extra,)?
            _values: $values,
            _n_values: usize,
        ) -> c_int {
            with_instance(instance, |i| {
                if n_vr == 0 {
                    Status::Ok
                } else {
                    i.refuse(concat!(stringify!($name), ": this FMU has Float64 variables only"))
                }
            })
        }
    )*};
}

no_such_type! {
    fmi3GetFloat32(*mut f32);
    fmi3GetInt8(*mut i8);
    fmi3GetUInt8(*mut u8);
    fmi3GetInt16(*mut i16);
    fmi3GetUInt16(*mut u16);
    fmi3GetInt32(*mut i32);
    fmi3GetUInt32(*mut u32);
    fmi3GetInt64(*mut i64);
    fmi3GetUInt64(*mut u64);
    fmi3GetBoolean(*mut bool);
    fmi3GetString(*mut *const c_char);
    fmi3GetBinary(*mut *const u8, *mut usize);
    fmi3SetFloat32(*const f32);
    fmi3SetInt8(*const i8);
    fmi3SetUInt8(*const u8);
    fmi3SetInt16(*const i16);
    fmi3SetUInt16(*const u16);
    fmi3SetInt32(*const i32);
    fmi3SetUInt32(*const u32);
    fmi3SetInt64(*const i64);
    fmi3SetUInt64(*const u64);
    fmi3SetBoolean(*const bool);
    fmi3SetString(*const *const c_char);
    fmi3SetBinary(*const *const u8, *const usize);
}

/// Functions of the interface this FMU does not provide (Model Exchange, Scheduled
/// Execution, clocks, event mode, derivatives, serialization): `fmi3Error` and a message.
macro_rules! unsupported {
    ($($name:ident($($arg:ty),*);)*) => {$(
        #[no_mangle]
        pub unsafe extern "C" fn $name(instance: Fmi3Instance $(, _: $arg)*) -> c_int {
            with_instance(instance, |i| {
                i.refuse(concat!(stringify!($name), " is not supported by this FMU (see its model description)"))
            })
        }
    )*};
}

unsupported! {
    fmi3EnterEventMode();
    fmi3GetClock(*const u32, usize, *mut bool);
    fmi3SetClock(*const u32, usize, *const bool);
    fmi3GetNumberOfVariableDependencies(u32, *mut usize);
    fmi3GetVariableDependencies(u32, *mut usize, *mut u32, *mut usize, *mut c_int, usize);
    fmi3SerializedFMUStateSize(*mut c_void, *mut usize);
    fmi3SerializeFMUState(*mut c_void, *mut u8, usize);
    fmi3DeserializeFMUState(*const u8, usize, *mut *mut c_void);
    fmi3GetDirectionalDerivative(*const u32, usize, *const u32, usize, *const f64, usize, *mut f64, usize);
    fmi3GetAdjointDerivative(*const u32, usize, *const u32, usize, *const f64, usize, *mut f64, usize);
    fmi3EnterConfigurationMode();
    fmi3ExitConfigurationMode();
    fmi3GetIntervalDecimal(*const u32, usize, *mut f64, *mut c_int);
    fmi3GetIntervalFraction(*const u32, usize, *mut u64, *mut u64, *mut c_int);
    fmi3GetShiftDecimal(*const u32, usize, *mut f64);
    fmi3GetShiftFraction(*const u32, usize, *mut u64, *mut u64);
    fmi3SetIntervalDecimal(*const u32, usize, *const f64);
    fmi3SetIntervalFraction(*const u32, usize, *const u64, *const u64);
    fmi3SetShiftDecimal(*const u32, usize, *const f64);
    fmi3SetShiftFraction(*const u32, usize, *const u64, *const u64);
    fmi3EvaluateDiscreteStates();
    fmi3UpdateDiscreteStates(*mut bool, *mut bool, *mut bool, *mut bool, *mut bool, *mut f64);
    fmi3EnterContinuousTimeMode();
    fmi3CompletedIntegratorStep(bool, *mut bool, *mut bool);
    fmi3SetTime(f64);
    fmi3SetContinuousStates(*const f64, usize);
    fmi3GetContinuousStateDerivatives(*mut f64, usize);
    fmi3GetEventIndicators(*mut f64, usize);
    fmi3GetContinuousStates(*mut f64, usize);
    fmi3GetNominalsOfContinuousStates(*mut f64, usize);
    fmi3GetNumberOfEventIndicators(*mut usize);
    fmi3GetNumberOfContinuousStates(*mut usize);
    fmi3GetOutputDerivatives(*const u32, usize, *const i32, *mut f64, usize);
    fmi3ActivateModelPartition(u32, f64);
}
