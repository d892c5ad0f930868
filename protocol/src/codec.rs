//! The wire codec: one format-version byte, then the message in postcard.
//! Messages larger than [`MAX_MESSAGE_BYTES`] are refused both ways, so a peer
//! cannot make us allocate without bound.

use crate::message::Message;

/// Bumped whenever a message's layout changes.
pub const FORMAT_VERSION: u8 = 3;

/// 1 MiB. It was 64 KiB (Zenoh's low-latency path, which hbt does not use,
/// and dora-rs's advice), but Alex's answer at the task initialization of
/// 100 robots and 500 goals carries 85 KB of protections (the conditions
/// each robot's work relies on), and the mission stopped there. Zenoh
/// fragments a large message; the bound still caps what a peer can make us
/// allocate.
pub const MAX_MESSAGE_BYTES: usize = 1024 * 1024;

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CodecError {
    #[error("message of {size} bytes is over the {limit}-byte limit")]
    TooLarge { size: usize, limit: usize },
    #[error("empty message")]
    Empty,
    #[error("message format version {found}, this build speaks {expected}")]
    Version { found: u8, expected: u8 },
    #[error("malformed message: {0}")]
    Malformed(String),
}

pub fn encode(msg: &Message) -> Result<Vec<u8>, CodecError> {
    let mut out = vec![FORMAT_VERSION];
    let body = postcard::to_allocvec(msg).map_err(|e| CodecError::Malformed(e.to_string()))?;
    out.extend_from_slice(&body);
    if out.len() > MAX_MESSAGE_BYTES {
        return Err(CodecError::TooLarge {
            size: out.len(),
            limit: MAX_MESSAGE_BYTES,
        });
    }
    Ok(out)
}

pub fn decode(bytes: &[u8]) -> Result<Message, CodecError> {
    if bytes.len() > MAX_MESSAGE_BYTES {
        return Err(CodecError::TooLarge {
            size: bytes.len(),
            limit: MAX_MESSAGE_BYTES,
        });
    }
    let (&version, body) = bytes.split_first().ok_or(CodecError::Empty)?;
    if version != FORMAT_VERSION {
        return Err(CodecError::Version {
            found: version,
            expected: FORMAT_VERSION,
        });
    }
    let (msg, rest) =
        postcard::take_from_bytes::<Message>(body).map_err(|e| CodecError::Malformed(e.to_string()))?;
    if !rest.is_empty() {
        return Err(CodecError::Malformed(format!("{} trailing bytes", rest.len())));
    }
    Ok(msg)
}
