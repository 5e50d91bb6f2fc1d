//! Device IO for Cohort: ATI Net F/T over UDP, CiA 402 drives over CAN, simulated devices.
