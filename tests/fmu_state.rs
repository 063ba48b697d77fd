//! The serialized FMU-state format: round trips are exact, anything else is refused.

use robot_arm_fmu::dynamics::Vec2;
use robot_arm_fmu::fmi::fmu_state::{Experiment, Snapshot, deserialize, serialize};
use robot_arm_fmu::fmi::model::{Model, with_start_values};
use robot_arm_fmu::fmi::status::State;
use robot_arm_fmu::models::{FidcController, OftcController, TwoLinkArm};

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
        m.reference.qd = Vec2::new(6.28, 6.28);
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

#[test]
fn round_trips_are_bitwise_exact() {
    round_trip_is_exact(&oftc());
    round_trip_is_exact(&running(|m: &mut FidcController| m.q = Vec2::new(0.2, 0.2)));
    round_trip_is_exact(&running(|m: &mut TwoLinkArm| m.tau = Vec2::new(0.1, 0.01)));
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
