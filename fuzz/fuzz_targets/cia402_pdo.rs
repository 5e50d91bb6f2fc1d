//! CiA 402 CST PDOs: layouts, then the bytes on the bus into a started drive and master.
#![no_main]

use cohort_io::cia402::fuzz_pdo;
use cohort_io::cia402::pdo::{Rpdo1, Tpdo1, Tpdo2};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    // Layout round trips; RPDO1 into an operational drive, TPDO1 / TPDO2 into the master,
    // applied and commanded torque within limits.
    fuzz_pdo(data);

    // A payload decodes exactly when it is long enough, and re-encodes to its leading bytes.
    match Rpdo1::decode(data) {
        Ok(p) => assert_eq!(&p.encode()[..], &data[..Rpdo1::LEN]),
        Err(_) => assert!(data.len() < Rpdo1::LEN),
    }
    match Tpdo1::decode(data) {
        Ok(p) => assert_eq!(&p.encode()[..], &data[..Tpdo1::LEN]),
        Err(_) => assert!(data.len() < Tpdo1::LEN),
    }
    match Tpdo2::decode(data) {
        Ok(p) => assert_eq!(&p.encode()[..], &data[..Tpdo2::LEN]),
        Err(_) => assert!(data.len() < Tpdo2::LEN),
    }
});
