//! Any bytes into the wire decoder: a typed error or a message that
//! re-encodes to something that decodes to the same message.
#![no_main]

use hbt_protocol::codec::{decode, encode};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(m) = decode(data) {
        let again = encode(&m).expect("a decoded message encodes");
        assert_eq!(decode(&again).expect("and decodes again"), m);
    }
});
