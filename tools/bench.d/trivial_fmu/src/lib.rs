//! The floor of an FMI master's loop: an FMI 2.0 Co-Simulation binary whose functions do the
//! least an FMU can do. `fmi2SetReal`/`fmi2GetReal` copy values to/from an array indexed by
//! value reference, `fmi2DoStep` returns fmi2OK, every other function returns fmi2OK. Packaged
//! by tools/bench with the modelDescription.xml of each real FMU, so that a
//! master (armfmu.master) makes exactly the same calls with the same value references.
//! No checks at all: benchmark use only.
#![allow(clippy::missing_safety_doc)]

use std::ffi::{c_char, c_int, c_uint, c_void};

const N: usize = 256;

struct Instance {
    reals: [f64; N],
    ints: [c_int; N],
}

type C = *mut c_void;

#[inline]
unsafe fn inst<'a>(c: C) -> &'a mut Instance {
    // SAFETY: `c` came from fmi2Instantiate (the FMI calling contract).
    unsafe { &mut *(c as *mut Instance) }
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
    c"default".as_ptr()
}
#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetVersion() -> *const c_char {
    c"2.0".as_ptr()
}
#[unsafe(no_mangle)]
pub extern "C" fn fmi2SetDebugLogging(_c: C, _on: c_int, _n: usize, _cats: *const *const c_char) -> c_int {
    0
}
#[unsafe(no_mangle)]
pub extern "C" fn fmi2Instantiate(_name: *const c_char, _kind: c_int, _guid: *const c_char, _res: *const c_char,
    _functions: *const c_void, _visible: c_int, _logging_on: c_int) -> C {
    Box::into_raw(Box::new(Instance { reals: [0.0; N], ints: [0; N] })).cast()
}
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2FreeInstance(c: C) {
    if !c.is_null() {
        // SAFETY: `c` came from Box::into_raw in fmi2Instantiate and is freed once.
        drop(unsafe { Box::from_raw(c as *mut Instance) });
    }
}
#[unsafe(no_mangle)]
pub extern "C" fn fmi2SetupExperiment(_c: C, _td: c_int, _tol: f64, _start: f64, _sd: c_int, _stop: f64) -> c_int {
    0
}
#[unsafe(no_mangle)]
pub extern "C" fn fmi2EnterInitializationMode(_c: C) -> c_int {
    0
}
#[unsafe(no_mangle)]
pub extern "C" fn fmi2ExitInitializationMode(_c: C) -> c_int {
    0
}
#[unsafe(no_mangle)]
pub extern "C" fn fmi2Terminate(_c: C) -> c_int {
    0
}
#[unsafe(no_mangle)]
pub extern "C" fn fmi2Reset(_c: C) -> c_int {
    0
}
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetReal(c: C, vr: *const c_uint, n: usize, v: *mut f64) -> c_int {
    // SAFETY: `vr` and `v` hold `n` elements (FMI contract).
    unsafe {
        let i = inst(c);
        for k in 0..n {
            *v.add(k) = i.reals[*vr.add(k) as usize % N];
        }
    }
    0
}
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetReal(c: C, vr: *const c_uint, n: usize, v: *const f64) -> c_int {
    // SAFETY: as above.
    unsafe {
        let i = inst(c);
        for k in 0..n {
            i.reals[*vr.add(k) as usize % N] = *v.add(k);
        }
    }
    0
}
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetInteger(c: C, vr: *const c_uint, n: usize, v: *mut c_int) -> c_int {
    // SAFETY: as above.
    unsafe {
        let i = inst(c);
        for k in 0..n {
            *v.add(k) = i.ints[*vr.add(k) as usize % N];
        }
    }
    0
}
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetInteger(c: C, vr: *const c_uint, n: usize, v: *const c_int) -> c_int {
    // SAFETY: as above.
    unsafe {
        let i = inst(c);
        for k in 0..n {
            i.ints[*vr.add(k) as usize % N] = *v.add(k);
        }
    }
    0
}
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetBoolean(c: C, vr: *const c_uint, n: usize, v: *mut c_int) -> c_int {
    // SAFETY: as above.
    unsafe { fmi2GetInteger(c, vr, n, v) }
}
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetBoolean(c: C, vr: *const c_uint, n: usize, v: *const c_int) -> c_int {
    // SAFETY: as above.
    unsafe { fmi2SetInteger(c, vr, n, v) }
}
#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetString(_c: C, _vr: *const c_uint, _n: usize, _v: *mut *const c_char) -> c_int {
    0
}
#[unsafe(no_mangle)]
pub extern "C" fn fmi2SetString(_c: C, _vr: *const c_uint, _n: usize, _v: *const *const c_char) -> c_int {
    0
}
#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetFMUstate(_c: C, _s: *mut *mut c_void) -> c_int {
    3
}
#[unsafe(no_mangle)]
pub extern "C" fn fmi2SetFMUstate(_c: C, _s: *mut c_void) -> c_int {
    3
}
#[unsafe(no_mangle)]
pub extern "C" fn fmi2FreeFMUstate(_c: C, _s: *mut *mut c_void) -> c_int {
    0
}
#[unsafe(no_mangle)]
pub extern "C" fn fmi2SerializedFMUstateSize(_c: C, _s: *mut c_void, _size: *mut usize) -> c_int {
    3
}
#[unsafe(no_mangle)]
pub extern "C" fn fmi2SerializeFMUstate(_c: C, _s: *mut c_void, _b: *mut c_char, _size: usize) -> c_int {
    3
}
#[unsafe(no_mangle)]
pub extern "C" fn fmi2DeSerializeFMUstate(_c: C, _b: *const c_char, _size: usize, _s: *mut *mut c_void) -> c_int {
    3
}
#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetDirectionalDerivative(_c: C, _u: *const c_uint, _nu: usize, _k: *const c_uint, _nk: usize,
    _dk: *const f64, _du: *mut f64) -> c_int {
    3
}
#[unsafe(no_mangle)]
pub extern "C" fn fmi2SetRealInputDerivatives(_c: C, _vr: *const c_uint, _n: usize, _o: *const c_int, _v: *const f64) -> c_int {
    3
}
#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetRealOutputDerivatives(_c: C, _vr: *const c_uint, _n: usize, _o: *const c_int, _v: *mut f64) -> c_int {
    3
}
#[unsafe(no_mangle)]
pub extern "C" fn fmi2DoStep(_c: C, _t: f64, _h: f64, _no_prior: c_int) -> c_int {
    0
}
#[unsafe(no_mangle)]
pub extern "C" fn fmi2CancelStep(_c: C) -> c_int {
    3
}
#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetStatus(_c: C, _k: c_int, _v: *mut c_int) -> c_int {
    2
}
#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetRealStatus(_c: C, _k: c_int, _v: *mut f64) -> c_int {
    2
}
#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetIntegerStatus(_c: C, _k: c_int, _v: *mut c_int) -> c_int {
    2
}
#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetBooleanStatus(_c: C, _k: c_int, _v: *mut c_int) -> c_int {
    2
}
#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetStringStatus(_c: C, _k: c_int, _v: *mut *const c_char) -> c_int {
    2
}
