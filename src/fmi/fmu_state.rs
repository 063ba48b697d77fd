//! FMU states: in-memory snapshots (fmi2GetFMUstate / fmi2SetFMUstate) and their serialized
//! form, a versioned, self-describing byte format — never raw memory or pointers.
//!
//! Layout (little-endian):
//! ```text
//! magic   8 bytes  "RAFMUST\0"
//! version u32      FORMAT_VERSION
//! guid    u64      FNV-1a of the FMU's GUID: another FMU's (or version's) bytes are refused
//! length  u32      bytes of the payload
//! payload          FMI state u8, flags u8 (experiment, stop time, stale outputs, Model Exchange),
//!                  start f64, stop f64, time f64,
//!                  every settable variable in declaration order (Real: f64, Integer: i32, Boolean: u8),
//!                  count u32 + the internal state's slots,
//!                  count u32 + the discrete state's slots
//! check   u64      FNV-1a of everything before it
//! ```
//!
//! The internal and discrete states are the typed fields a model declares once
//! ([`Model::internal_state`], [`Model::discrete_state`] through [`StateFields`]), in 8-byte
//! slots: an f64 as itself (finite), a bool as the integer 0 or 1, a u64 as two slots, its high
//! and low 32-bit words. No slot of a valid state holds the bits of a NaN or an infinity, so an
//! overwritten slot is refused whatever its type.
//!
//! Version 2 added the Model Exchange states (Event Mode 5, Continuous-Time Mode 6), the flag
//! bit 3 (the instance is a Model Exchange one) and the discrete state after the internal state
//! (TwoLinkArm: the time and the stick/slip mode of each joint; empty for the others). Version 3
//! writes bools and u64s as integers (version 2 wrote them as f64s). Earlier versions are refused.
//! FMI 3.0 instances write the same bytes; Scheduled Execution's Clock Activation Mode is
//! state 7 (a state no FMI 2.0 instance writes, so version 3 still reads every FMI 2.0 state).

use super::model::{Access, Model, guid};
use super::status::State;
use crate::dynamics::Vec2;

const MAGIC: &[u8; 8] = b"RAFMUST\0";
pub const FORMAT_VERSION: u32 = 3;
const HEADER: usize = 8 + 4 + 8 + 4;

/// The experiment of fmi2SetupExperiment.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Experiment {
    pub start: f64,
    pub stop: Option<f64>,
}

/// Everything needed to continue a simulation bitwise identically.
#[derive(Clone)]
pub struct Snapshot<M: Model> {
    /// The FMI state to resume in (never `Error`: a rejected call changed nothing).
    pub state: State,
    pub model: M,
    pub experiment: Option<Experiment>,
    pub time: f64,
    pub initial_outputs_stale: bool,
    /// Taken from a Model Exchange instance (restored only into one).
    pub model_exchange: bool,
}

fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3))
}

fn state_code(s: State) -> u8 {
    match s {
        State::Instantiated => 0,
        State::InitializationMode => 1,
        State::StepComplete => 2,
        State::Terminated => 3,
        State::Error => 4,
        State::EventMode => 5,
        State::ContinuousTimeMode => 6,
        State::ClockActivationMode => 7,
    }
}

/// The typed fields of a model's state beyond its variables, visited in one fixed order by
/// [`Model::internal_state`] and [`Model::discrete_state`]: to count them, to write them (the
/// values are read) and to read them (the values are overwritten). `Err` is a reader's
/// refusal, passed on.
pub trait StateFields {
    fn f64(&mut self, name: &str, x: &mut f64) -> Result<(), String>;
    fn u64(&mut self, name: &str, x: &mut u64) -> Result<(), String>;
    fn bool(&mut self, name: &str, x: &mut bool) -> Result<(), String>;
}

impl dyn StateFields + '_ {
    /// The two components of a vector.
    pub fn vec2(&mut self, name: &str, v: &mut Vec2) -> Result<(), String> {
        self.f64(name, &mut v[0])?;
        self.f64(name, &mut v[1])
    }

    pub fn bools(&mut self, name: &str, values: &mut [bool]) -> Result<(), String> {
        values.iter_mut().try_for_each(|b| self.bool(name, b))
    }
}

/// Counts the 8-byte slots of the fields.
#[derive(Default)]
struct SlotCount(usize);

impl StateFields for SlotCount {
    fn f64(&mut self, _: &str, _: &mut f64) -> Result<(), String> {
        self.0 += 1;
        Ok(())
    }
    fn u64(&mut self, _: &str, _: &mut u64) -> Result<(), String> {
        self.0 += 2;
        Ok(())
    }
    fn bool(&mut self, _: &str, _: &mut bool) -> Result<(), String> {
        self.0 += 1;
        Ok(())
    }
}

/// Appends the fields' slots, little-endian.
struct SlotWriter<'a>(&'a mut Vec<u8>);

impl StateFields for SlotWriter<'_> {
    fn f64(&mut self, _: &str, x: &mut f64) -> Result<(), String> {
        self.0.extend_from_slice(&x.to_le_bytes());
        Ok(())
    }
    fn u64(&mut self, _: &str, x: &mut u64) -> Result<(), String> {
        self.0.extend_from_slice(&(*x >> 32).to_le_bytes());
        self.0.extend_from_slice(&(*x & 0xffff_ffff).to_le_bytes());
        Ok(())
    }
    fn bool(&mut self, _: &str, b: &mut bool) -> Result<(), String> {
        self.0.extend_from_slice(&u64::from(*b).to_le_bytes());
        Ok(())
    }
}

/// Reads the fields' slots, refusing a non-finite f64, a bool other than 0 or 1 and a word
/// wider than 32 bits.
struct SlotReader<'c, 'a>(&'c mut Cursor<'a>);

impl SlotReader<'_, '_> {
    fn word(&mut self, name: &str) -> Result<u64, String> {
        match self.0.u64()? {
            w if w >> 32 == 0 => Ok(w),
            w => Err(format!("{name}: word 0x{w:016x} is not a 32-bit word")),
        }
    }
}

impl StateFields for SlotReader<'_, '_> {
    fn f64(&mut self, name: &str, x: &mut f64) -> Result<(), String> {
        match self.0.f64()? {
            v if v.is_finite() => {
                *x = v;
                Ok(())
            }
            v => Err(format!("{name} = {v} is not finite")),
        }
    }
    fn u64(&mut self, name: &str, x: &mut u64) -> Result<(), String> {
        let high = self.word(name)?;
        *x = high << 32 | self.word(name)?;
        Ok(())
    }
    fn bool(&mut self, name: &str, b: &mut bool) -> Result<(), String> {
        match self.0.u64()? {
            v @ (0 | 1) => {
                *b = v == 1;
                Ok(())
            }
            v => Err(format!("{name} = {v} is not 0 or 1")),
        }
    }
}

/// The number of slots the fields visited by `visit` take.
fn slot_count<M: Model>(visit: fn(&mut M, &mut dyn StateFields) -> Result<(), String>) -> usize {
    let mut count = SlotCount::default();
    visit(&mut M::default(), &mut count).expect("counting refuses nothing");
    count.0
}

/// Appends `count u32` and the slots of the fields `visit` declares.
fn write_fields<M: Model>(
    payload: &mut Vec<u8>,
    model: &mut M,
    visit: fn(&mut M, &mut dyn StateFields) -> Result<(), String>,
) {
    let mut slots = Vec::new();
    visit(model, &mut SlotWriter(&mut slots)).expect("writing refuses nothing");
    payload.extend_from_slice(&((slots.len() / 8) as u32).to_le_bytes());
    payload.extend_from_slice(&slots);
}

/// Reads `count u32` and the slots of the fields `visit` declares into `model`.
fn read_fields<M: Model>(
    c: &mut Cursor,
    model: &mut M,
    what: &str,
    visit: fn(&mut M, &mut dyn StateFields) -> Result<(), String>,
) -> Result<(), String> {
    let n = c.u32()? as usize;
    let expected = slot_count::<M>(visit);
    if n != expected {
        return Err(format!("serialized FMU state has {n} {what} values, expected {expected}"));
    }
    visit(model, &mut SlotReader(c)).map_err(|e| format!("serialized FMU state: {e}"))
}

pub fn serialize<M: Model>(snapshot: &Snapshot<M>) -> Vec<u8> {
    let mut payload = Vec::with_capacity(256);
    let flags = snapshot.experiment.is_some() as u8
        | (snapshot.experiment.and_then(|e| e.stop).is_some() as u8) << 1
        | (snapshot.initial_outputs_stale as u8) << 2
        | (snapshot.model_exchange as u8) << 3;
    payload.extend_from_slice(&[state_code(snapshot.state), flags]);
    let (start, stop) = snapshot.experiment.map_or((0.0, 0.0), |e| (e.start, e.stop.unwrap_or(0.0)));
    for x in [start, stop, snapshot.time] {
        payload.extend_from_slice(&x.to_le_bytes());
    }
    for v in M::VARIABLES {
        match v.access {
            Access::Real { get, set: Some(_) } => {
                payload.extend_from_slice(&get(&snapshot.model).to_le_bytes())
            }
            Access::Integer { get, set: Some(_) } => {
                payload.extend_from_slice(&get(&snapshot.model).to_le_bytes())
            }
            Access::Boolean { get, set: Some(_) } => payload.push(get(&snapshot.model) as u8),
            _ => {}
        }
    }
    // the visits take the model mutably (one declaration reads and writes): a copy
    let mut model = snapshot.model.clone();
    write_fields(&mut payload, &mut model, M::internal_state);
    write_fields(&mut payload, &mut model, M::discrete_state);

    let mut bytes = Vec::with_capacity(HEADER + payload.len() + 8);
    bytes.extend_from_slice(MAGIC);
    bytes.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    bytes.extend_from_slice(&fnv1a(guid::<M>().as_bytes()).to_le_bytes());
    bytes.extend_from_slice(&(payload.len() as u32).to_le_bytes());
    bytes.extend_from_slice(&payload);
    let check = fnv1a(&bytes);
    bytes.extend_from_slice(&check.to_le_bytes());
    bytes
}

/// Reads bytes in order, failing with a reason instead of running past the end.
struct Cursor<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Cursor<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
        let end = self
            .at
            .checked_add(n)
            .filter(|&e| e <= self.bytes.len())
            .ok_or("serialized FMU state is truncated")?;
        let out = &self.bytes[self.at..end];
        self.at = end;
        Ok(out)
    }
    fn u8(&mut self) -> Result<u8, String> {
        Ok(self.take(1)?[0])
    }
    fn u32(&mut self) -> Result<u32, String> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().expect("4 bytes")))
    }
    fn u64(&mut self) -> Result<u64, String> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().expect("8 bytes")))
    }
    fn f64(&mut self) -> Result<f64, String> {
        Ok(f64::from_le_bytes(self.take(8)?.try_into().expect("8 bytes")))
    }
}

pub fn deserialize<M: Model>(bytes: &[u8]) -> Result<Snapshot<M>, String> {
    let mut c = Cursor { bytes, at: 0 };
    let length = read_header::<M>(&mut c)?;
    let Head { state, flags, experiment, time } = read_head::<M>(&mut c)?;
    let model_exchange = flags & 8 != 0;
    let mut model = M::default();
    read_variables(&mut c, &mut model)?;
    // Before initialization the set may be incomplete, hence inconsistent (it is checked at
    // fmi2ExitInitializationMode); from step mode on it was checked when it was applied.
    if matches!(
        state,
        State::StepComplete
            | State::Terminated
            | State::EventMode
            | State::ContinuousTimeMode
            | State::ClockActivationMode
    ) {
        model.validate_parameters().map_err(|e| format!("serialized FMU state: {e}"))?;
    }
    read_fields(&mut c, &mut model, "internal", M::internal_state)?;
    model.restored().map_err(|e| format!("serialized FMU state: {e}"))?;
    read_fields(&mut c, &mut model, "discrete-state", M::discrete_state)?;
    if c.at != HEADER + length {
        return Err("serialized FMU state payload has trailing bytes".into());
    }
    Ok(Snapshot { state, model, experiment, time, initial_outputs_stale: flags & 4 != 0, model_exchange })
}

/// Magic, version, FMU and checksum: the payload's length if they are this FMU's.
fn read_header<M: Model>(c: &mut Cursor) -> Result<usize, String> {
    let bytes = c.bytes;
    if c.take(8).map_err(|_| "serialized FMU state is too short to be one".to_string())? != MAGIC {
        return Err("not a serialized FMU state of this project (bad magic)".into());
    }
    let version = c.u32()?;
    if version != FORMAT_VERSION {
        return Err(format!(
            "serialized FMU state format {version} is not supported (this FMU reads {FORMAT_VERSION})"
        ));
    }
    if c.u64()? != fnv1a(guid::<M>().as_bytes()) {
        return Err(format!(
            "serialized FMU state belongs to another FMU or version (not {})",
            M::MODEL_IDENTIFIER
        ));
    }
    let length = c.u32()? as usize;
    if bytes.len() != HEADER + length + 8 {
        return Err(format!(
            "serialized FMU state has {} bytes, its header says {}",
            bytes.len(),
            HEADER + length + 8
        ));
    }
    let check = u64::from_le_bytes(bytes[HEADER + length..].try_into().expect("8 bytes"));
    if check != fnv1a(&bytes[..HEADER + length]) {
        return Err("serialized FMU state is corrupt (checksum mismatch)".into());
    }
    Ok(length)
}

/// The payload's fixed head.
struct Head {
    state: State,
    flags: u8,
    experiment: Option<Experiment>,
    time: f64,
}

/// The FMI state, the flags, the experiment and the time, each possible for this FMU.
fn read_head<M: Model>(c: &mut Cursor) -> Result<Head, String> {
    let state = match c.u8()? {
        0 => State::Instantiated,
        1 => State::InitializationMode,
        2 => State::StepComplete,
        3 => State::Terminated,
        5 => State::EventMode,
        6 => State::ContinuousTimeMode,
        7 => State::ClockActivationMode,
        other => return Err(format!("serialized FMU state has an invalid FMI state {other}")),
    };
    let flags = c.u8()?;
    if flags & !0b1111 != 0 {
        return Err(format!("serialized FMU state has invalid flags 0x{flags:02x}"));
    }
    let model_exchange = flags & 8 != 0;
    if model_exchange && M::MODEL_EXCHANGE.is_none() {
        return Err(format!(
            "serialized FMU state is a Model Exchange state, but {} has no Model Exchange interface",
            M::MODEL_IDENTIFIER
        ));
    }
    if state == State::ClockActivationMode && (model_exchange || M::SCHEDULED_EXECUTION.is_none()) {
        return Err(format!(
            "serialized FMU state: state {state} occurs only in a Scheduled Execution instance of {}",
            M::MODEL_IDENTIFIER
        ));
    }
    let me_state = matches!(state, State::EventMode | State::ContinuousTimeMode);
    if (me_state && !model_exchange) || (state == State::StepComplete && model_exchange) {
        let kind = if model_exchange { "Model Exchange" } else { "Co-Simulation" };
        return Err(format!("serialized FMU state: state {state} does not occur in a {kind} instance"));
    }
    let (start, stop, time) = (c.f64()?, c.f64()?, c.f64()?);
    if ![start, stop, time].iter().all(|x| x.is_finite()) {
        return Err("serialized FMU state has a non-finite time".into());
    }
    let experiment = (flags & 1 != 0).then_some(Experiment { start, stop: (flags & 2 != 0).then_some(stop) });
    Ok(Head { state, flags, experiment, time })
}

/// Every settable variable, checked against its declaration.
fn read_variables<M: Model>(c: &mut Cursor, model: &mut M) -> Result<(), String> {
    for v in M::VARIABLES {
        match v.access {
            Access::Real { set: Some(set), .. } => {
                let x = c.f64()?;
                if !(x.is_finite() && v.min <= x && x <= v.max) {
                    return Err(format!("serialized FMU state: \"{}\" = {x} is not a valid value", v.name));
                }
                set(model, x);
            }
            Access::Integer { set: Some(set), .. } => {
                let i = c.u32()? as i32;
                if !(v.min <= f64::from(i) && f64::from(i) <= v.max) {
                    return Err(format!(
                        "serialized FMU state: Integer \"{}\" = {i} is not a valid value",
                        v.name
                    ));
                }
                set(model, i);
            }
            Access::Boolean { set: Some(set), .. } => match c.u8()? {
                b @ (0 | 1) => set(model, b == 1),
                b => return Err(format!("serialized FMU state: Boolean \"{}\" = {b} is not 0 or 1", v.name)),
            },
            _ => {}
        }
    }
    Ok(())
}
