//! cannelloni v2 DATA packets (CAN over UDP).
#![no_main]

use cohort_io::can::cannelloni::{decode_packet, encoded_frame_len, HEADER_LEN};
use cohort_io::can::fuzz_cannelloni;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    // Decode; whatever decodes re-encodes to the same header, frames and size.
    fuzz_cannelloni(data);

    // An accepted packet's header comes from its first bytes and its frames fill the rest.
    let mut frames = Vec::new();
    if let Ok(h) = decode_packet(data, &mut frames) {
        assert_eq!((h.seq_no, h.count.to_be_bytes()), (data[2], [data[3], data[4]]));
        let body: usize = frames.iter().map(encoded_frame_len).sum();
        assert_eq!(HEADER_LEN + body, data.len());
    }
});
