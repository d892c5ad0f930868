//! The wire codec: round trips, and every kind of bad input is a typed error.

use hbt_protocol::codec::{CodecError, FORMAT_VERSION, MAX_MESSAGE_BYTES, decode, encode};
use hbt_protocol::message::{Message, Observation, TickMsg};
use hbt_protocol::{Atom, ObjId, PredId, RobotIdx};

fn tick_msg(atoms: usize) -> Message {
    Message::Tick(TickMsg {
        tick: 7,
        observation: Observation {
            robot: RobotIdx(1),
            tick: 7,
            visible: vec![ObjId(0), ObjId(1)],
            atoms: (0..atoms)
                .map(|i| Atom::new(PredId(1), &[ObjId(i as u16), ObjId(2)]))
                .collect(),
        },
        statuses: vec![],
        protect: vec![],
    })
}

#[test]
fn round_trip() {
    let m = tick_msg(3);
    let bytes = encode(&m).unwrap();
    assert_eq!(bytes[0], FORMAT_VERSION);
    assert_eq!(decode(&bytes).unwrap(), m);
}

#[test]
fn bad_input_is_an_error() {
    assert_eq!(decode(&[]).unwrap_err(), CodecError::Empty);
    assert!(matches!(
        decode(&[FORMAT_VERSION + 1, 0]).unwrap_err(),
        CodecError::Version { .. }
    ));
    assert!(matches!(
        decode(&[FORMAT_VERSION, 0xff, 0xff, 0xff]).unwrap_err(),
        CodecError::Malformed(_)
    ));
    let mut bytes = encode(&tick_msg(3)).unwrap();
    bytes.truncate(bytes.len() - 2);
    assert!(matches!(decode(&bytes).unwrap_err(), CodecError::Malformed(_)));
    let mut bytes = encode(&tick_msg(3)).unwrap();
    bytes.push(0);
    assert!(matches!(decode(&bytes).unwrap_err(), CodecError::Malformed(_)));
    let big = vec![FORMAT_VERSION; MAX_MESSAGE_BYTES + 1];
    assert!(matches!(decode(&big).unwrap_err(), CodecError::TooLarge { .. }));
}

#[test]
fn oversized_messages_are_not_encoded() {
    assert!(matches!(
        encode(&tick_msg(MAX_MESSAGE_BYTES / 2)).unwrap_err(),
        CodecError::TooLarge { .. }
    ));
}

#[test]
fn garbage_is_refused_as_malformed_or_decodes_to_a_message_that_encodes_back() {
    // A seeded stream of random byte strings (xorshift) behind the right
    // version byte, all decoded: each is a typed error that says what is
    // wrong, or a message whose encoding decodes to itself (a random
    // string can be a valid message).
    let mut x: u64 = 0x2545_f491_4f6c_dd1d;
    let (mut refused, mut decoded) = (0, 0);
    for len in 0..2000usize {
        let mut buf = vec![FORMAT_VERSION];
        for _ in 0..len % 97 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            buf.push(x as u8);
        }
        match decode(&buf) {
            Err(CodecError::Malformed(why)) => {
                assert!(!why.is_empty(), "{buf:?}");
                refused += 1;
            }
            Err(e) => panic!("{buf:?}: {e} (only Malformed fits a short string behind the version)"),
            Ok(m) => {
                let again = encode(&m).unwrap();
                let back = decode(&again).unwrap();
                assert_eq!(encode(&back).unwrap(), again, "{buf:?}");
                decoded += 1;
            }
        }
    }
    assert_eq!(refused + decoded, 2000);
    assert!(refused > 1000, "most random strings are refused: {refused}");
    // Behind a wrong version byte, the same strings are refused for it.
    for v in [0u8, FORMAT_VERSION + 1, 0xff] {
        assert_eq!(
            decode(&[v, 1, 2, 3]).unwrap_err(),
            CodecError::Version {
                found: v,
                expected: FORMAT_VERSION
            }
        );
    }
}
