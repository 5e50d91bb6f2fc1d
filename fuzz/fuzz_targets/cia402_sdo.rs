//! CiA 402 SDO: request / response parsers, the simulated drive's server, the client.
#![no_main]

use cohort_io::cia402::fuzz_sdo;
use cohort_io::cia402::sdo::{SdoRequest, SdoResponse};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    // Parser round trips, well-formed server answers, the client with a transfer in flight.
    fuzz_sdo(data);

    // Whatever parses keeps its index and sub-index (bytes 1..4) and its command class.
    if let Ok(r) = SdoRequest::parse(data) {
        let b = r.encode();
        assert_eq!((b[0] >> 5, &b[1..4]), (data[0] >> 5, &data[1..4]));
    }
    if let Ok(r) = SdoResponse::parse(data) {
        let b = r.encode();
        assert_eq!((b[0] >> 5, &b[1..4]), (data[0] >> 5, &data[1..4]));
    }
});
