//! Device IO for Cohort (docs/protocols.md): the ATI Net F/T force sensor over UDP (RDT), CANopen
//! CiA 402 drives over CAN (SocketCAN or cannelloni CAN-over-UDP), and simulated devices that
//! speak the same bytes, so the whole IO path runs on a machine without hardware.

pub mod can;
pub mod cia402;
pub mod hil;
pub mod netft;
pub mod pose;
pub mod robot;
pub mod station;
