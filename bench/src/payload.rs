//! The message of the ping-pong: 128 bytes, `#[repr(C)]`.

use iceoryx2::prelude::ZeroCopySend;

/// The message: word 0 the sequence number, word 1 the send time (ns since the
/// parent's start), the rest filler the peer must echo unchanged.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Payload {
    pub words: [u64; 16],
}

const _: () = assert!(std::mem::size_of::<Payload>() == 128);

// SAFETY: `#[repr(C)]`, `Copy`, sixteen integers: no pointer, no heap, no
// lifetime. The type name carries the layout's version.
unsafe impl ZeroCopySend for Payload {
    unsafe fn type_name() -> &'static str {
        "maglev::pingpong::Payload/v1"
    }
}

impl Payload {
    pub fn new(seq: u64, sent_ns: u64) -> Payload {
        let mut words = [0u64; 16];
        words[0] = seq;
        words[1] = sent_ns;
        for (i, w) in words.iter_mut().enumerate().skip(2) {
            *w = seq
                .wrapping_mul(0x9e37_79b9_7f4a_7c15)
                .rotate_left(i as u32);
        }
        Payload { words }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn payload_is_128_bytes_and_echo_checks_every_word() {
        assert_eq!(std::mem::size_of::<Payload>(), 128);
        let a = Payload::new(7, 1234);
        let mut b = a;
        b.words[15] ^= 1;
        assert_ne!(a, b);
        assert_eq!(a.words[0], 7);
        assert_eq!(a.words[1], 1234);
    }
}
