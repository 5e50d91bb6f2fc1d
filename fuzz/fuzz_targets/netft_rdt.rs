//! ATI Net F/T RDT: requests, single records and multi-record datagrams.
#![no_main]

use cohort_io::netft::{self, rdt, Record};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    // Request and datagram round trips, status classification, sequence accounting.
    netft::fuzz_parse_record(data);

    // The entry point only discards `Record::decode`; its result must be the bytes again.
    if let Ok(r) = Record::decode(data) {
        assert_eq!(&r.encode()[..], data);
    }
    // A datagram is accepted exactly when it is a non-zero multiple of 36 bytes.
    let whole = !data.is_empty() && data.len().is_multiple_of(rdt::RECORD_LEN);
    match rdt::decode_datagram(data) {
        Ok(records) => assert!(whole && records.len() == data.len() / rdt::RECORD_LEN),
        Err(_) => assert!(!whole),
    }
});
