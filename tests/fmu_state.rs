//! The serialized FMU-state format: round trips are exact, anything else is refused.

use std::f64::consts::TAU;

use robot_arm_fmu::dynamics::Vec2;
use robot_arm_fmu::fmi::fmu_state::{Experiment, Snapshot, deserialize, serialize};
use robot_arm_fmu::fmi::model::{Model, with_start_values};
use robot_arm_fmu::fmi::status::State;
use robot_arm_fmu::models::{FidcController, OftcController, TrajectoryGenerator, TwoLinkArm};

/// A snapshot in the middle of a run, with non-default inputs and parameters.
fn running<M: Model>(prepare: impl FnOnce(&mut M)) -> Snapshot<M> {
    let mut model = with_start_values::<M>();
    prepare(&mut model);
    model.initialize(0.0).unwrap();
    for k in 0..100 {
        model.do_step(k as f64 * 5e-5, 5e-5).unwrap();
    }
    Snapshot {
        state: State::StepComplete,
        model,
        experiment: Some(Experiment { start: 0.0, stop: Some(10.0) }),
        time: 100.0 * 5e-5,
        initial_outputs_stale: false,
        model_exchange: false,
    }
}

fn oftc() -> Snapshot<OftcController> {
    running(|m: &mut OftcController| {
        m.q = Vec2::new(0.2, 0.2);
        m.reference.qd = Vec2::new(TAU, TAU);
        m.observer_friction = true;
    })
}

fn round_trip_is_exact<M: Model>(snapshot: &Snapshot<M>) {
    let bytes = serialize(snapshot);
    let back = deserialize::<M>(&bytes).expect("own bytes decode");
    assert_eq!(serialize(&back), bytes, "re-serialization differs");
    // Continuing from the restored model is bitwise identical.
    let (mut a, mut b) = (snapshot.model.clone(), back.model);
    for k in 100..200 {
        a.do_step(k as f64 * 5e-5, 5e-5).unwrap();
        b.do_step(k as f64 * 5e-5, 5e-5).unwrap();
    }
    assert_eq!(
        serialize(&Snapshot { model: a, ..snapshot.clone() }),
        serialize(&Snapshot { model: b, ..snapshot.clone() })
    );
}

/// Law 2 estimating: its ESO, θ̂, P and filter are all in the state.
fn sampled() -> Snapshot<OftcController> {
    running(|m: &mut OftcController| {
        m.q = Vec2::new(0.2, 0.2);
        m.reference.qd = Vec2::new(TAU, TAU);
        m.law = 2;
        m.adapt.adapt = 1;
        m.adapt.omega_f = 2e4; // warm within the 100 steps: the estimator has run
    })
}

/// The arm with a noisy encoder (the generator's u64 state moves) and joint 2 stuck.
fn noisy_arm() -> Snapshot<TwoLinkArm> {
    running(|m: &mut TwoLinkArm| {
        m.tau = Vec2::new(0.1, 0.0);
        m.encoder.noise_std = Vec2::new(1e-3, 1e-3);
        m.disturbance.amplitude = Vec2::zeros();
    })
}

#[test]
fn round_trips_are_bitwise_exact() {
    round_trip_is_exact(&oftc());
    round_trip_is_exact(&sampled());
    round_trip_is_exact(&running(|m: &mut FidcController| m.q = Vec2::new(0.2, 0.2)));
    round_trip_is_exact(&running(|m: &mut TwoLinkArm| m.tau = Vec2::new(0.1, 0.01)));
    round_trip_is_exact(&noisy_arm());
    round_trip_is_exact(&running(|_: &mut TrajectoryGenerator| {}));
}

#[test]
fn the_typed_fields_are_in_the_state() {
    let s = sampled();
    assert_eq!(s.model.sampled.filter.count, 100.0, "law 2 did not run");
    let arm = noisy_arm();
    assert!(arm.model.state.stuck[1], "joint 2 is not stuck");
    let back = deserialize::<TwoLinkArm>(&serialize(&arm)).expect("own bytes decode").model;
    assert_eq!((back.encoder.rng, back.state.stuck), (arm.model.encoder.rng, arm.model.state.stuck));
}

/// FNV-1a, the format's checksum.
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3))
}

/// `bytes` with the 8-byte slot at `at` replaced and the checksum recomputed.
fn with_slot(bytes: &[u8], at: usize, slot: [u8; 8]) -> Vec<u8> {
    let mut out = bytes[..bytes.len() - 8].to_vec();
    out[at..at + 8].copy_from_slice(&slot);
    let check = fnv1a(&out);
    out.extend_from_slice(&check.to_le_bytes());
    out
}

/// The internal state's slots of serialized `bytes` (`internal` slots, then `discrete` ones).
fn internal_slots(bytes: &[u8], internal: usize, discrete: usize) -> std::ops::Range<usize> {
    let end = bytes.len() - 8 - 8 * discrete - 4;
    let start = end - 8 * internal;
    assert_eq!(u32::from_le_bytes(bytes[start - 4..start].try_into().unwrap()) as usize, internal);
    start..end
}

/// Every slot of the internal state overwritten with a NaN or an infinity is refused, whatever
/// its type; the checksum is right each time (the slot written back unchanged is accepted).
fn every_internal_slot_is_checked<M: Model>(snapshot: &Snapshot<M>, internal: usize, discrete: usize) {
    let bytes = serialize(snapshot);
    let slots = internal_slots(&bytes, internal, discrete);
    let same: [u8; 8] = bytes[slots.start..slots.start + 8].try_into().unwrap();
    assert!(deserialize::<M>(&with_slot(&bytes, slots.start, same)).is_ok());
    for at in slots.step_by(8) {
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let accepted = deserialize::<M>(&with_slot(&bytes, at, bad.to_le_bytes())).is_ok();
            assert!(!accepted, "{}: slot at {at} = {bad} accepted", M::MODEL_IDENTIFIER);
        }
    }
}

#[test]
fn no_internal_slot_takes_a_nan_or_an_infinity() {
    every_internal_slot_is_checked(&sampled(), 8 + 154, 0);
    every_internal_slot_is_checked(&noisy_arm(), 10, 3);
    every_internal_slot_is_checked(&running(|m: &mut FidcController| m.q = Vec2::new(0.2, 0.2)), 2, 0);
}

#[test]
fn bools_and_words_are_integers_in_range() {
    let arm = noisy_arm();
    let bytes = serialize(&arm);
    let slots = internal_slots(&bytes, 10, 3);
    let slot = |k: usize| slots.start + 8 * k;
    // q, qd (4), stuck (2: the integer 0 or 1), q_meas (2), the generator's high and low words (2)
    for (k, bad) in [(4, 2u64), (5, 1 << 63), (8, 1 << 32), (9, u64::MAX)] {
        assert!(
            deserialize::<TwoLinkArm>(&with_slot(&bytes, slot(k), bad.to_le_bytes())).is_err(),
            "slot {k}"
        );
    }
    let (high, low) = (arm.model.encoder.rng >> 32, arm.model.encoder.rng & 0xffff_ffff);
    assert_eq!(bytes[slot(8)..slot(8) + 8], high.to_le_bytes());
    assert_eq!(bytes[slot(9)..slot(9) + 8], low.to_le_bytes());
    assert_eq!(bytes[slot(5)..slot(5) + 8], 1u64.to_le_bytes(), "joint 2 stuck");
    // the generator state 0 and a stuck joint that moves are not possible states
    let zero = with_slot(&with_slot(&bytes, slot(8), [0; 8]), slot(9), [0; 8]);
    assert!(deserialize::<TwoLinkArm>(&zero).is_err());
    assert!(deserialize::<TwoLinkArm>(&with_slot(&bytes, slot(3), 0.5f64.to_le_bytes())).is_err());
}

#[test]
fn truncated_and_empty_bytes_are_refused() {
    let bytes = serialize(&oftc());
    for n in 0..bytes.len() {
        assert!(deserialize::<OftcController>(&bytes[..n]).is_err(), "accepted {n} of {} bytes", bytes.len());
    }
    let mut longer = bytes.clone();
    longer.push(0);
    assert!(deserialize::<OftcController>(&longer).is_err());
}

#[test]
fn every_single_bit_flip_is_refused() {
    let bytes = serialize(&oftc());
    for bit in 0..bytes.len() * 8 {
        let mut flipped = bytes.clone();
        flipped[bit / 8] ^= 1 << (bit % 8);
        assert!(deserialize::<OftcController>(&flipped).is_err(), "bit {bit} flipped was accepted");
    }
}

#[test]
fn another_fmus_bytes_are_refused() {
    let fidc = serialize(&running(|m: &mut FidcController| m.q = Vec2::new(0.2, 0.2)));
    let err = deserialize::<OftcController>(&fidc).err().expect("refused");
    assert!(err.contains("another FMU"), "{err}");
    assert!(deserialize::<TwoLinkArm>(&serialize(&oftc())).is_err());
}

#[test]
fn random_bytes_are_refused() {
    // xorshift64*: deterministic pseudo-random inputs of many lengths, some with our magic.
    let mut x: u64 = 0x2545_f491_4f6c_dd1d;
    let mut next = || {
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        x.wrapping_mul(0x2545_f491_4f6c_dd1d)
    };
    let template = serialize(&oftc());
    for case in 0..2000 {
        let len = (next() % 400) as usize;
        let mut bytes: Vec<u8> = (0..len).map(|_| next() as u8).collect();
        if case % 2 == 0 && len >= 24 {
            bytes[..24].copy_from_slice(&template[..24]); // a valid header, garbage after it
        }
        assert!(deserialize::<OftcController>(&bytes).is_err(), "case {case} accepted");
    }
}
