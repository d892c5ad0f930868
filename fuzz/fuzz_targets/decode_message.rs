//! Any bytes into the wire decoder: a typed error or a message that
//! re-encodes to bytes that decode and encode to the same bytes again.
//! (Bytes, not values: a float field may decode to NaN, which equals
//! nothing, itself included.)
#![no_main]

use hbt_protocol::codec::{decode, encode};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(m) = decode(data) {
        let again = encode(&m).expect("a decoded message encodes");
        let back = decode(&again).expect("and decodes again");
        assert_eq!(encode(&back).expect("and encodes again"), again);
    }
});
