//! The simulated drive's SDO expedited server: uploads from the object dictionary (live
//! values refreshed first), downloads through the device rules of [`super::sim_od::sdo_write`]
//! with their side effects (heartbeat time reschedules the producer, consumer heartbeat time
//! restarts the consumer; controlword, target torque and mode act at once), aborts with
//! CiA 301 codes, segmented / block requests answered with abort 0x05040001, malformed
//! requests ignored and counted.

use super::cob;
use super::od;
use super::sdo::{abort, SdoParseError, SdoRequest, SdoResponse};
use super::sim_drive::SimDrive;
use super::sim_od;
use crate::can::CanFrame;
use std::time::Duration;

impl SimDrive {
    pub(super) fn sdo_request(&mut self, now: Duration, data: &[u8], out: &mut Vec<CanFrame>) {
        let reply = match SdoRequest::parse(data) {
            Err(SdoParseError::Malformed) => {
                self.counters.malformed += 1;
                return;
            }
            Ok(SdoRequest::Abort { .. }) => return,
            Err(SdoParseError::Unsupported { index, sub }) => SdoResponse::Abort { index, sub, code: abort::BAD_COMMAND },
            Ok(SdoRequest::Upload { index, sub }) => {
                self.refresh();
                match self.od.read(index, sub) {
                    Ok((data, len)) => SdoResponse::Upload { index, sub, data, len: len as u8 },
                    Err(code) => SdoResponse::Abort { index, sub, code },
                }
            }
            Ok(SdoRequest::Download { index, sub, data, len }) => {
                match sim_od::sdo_write(&mut self.od, index, sub, &data[..len as usize]) {
                    Ok(()) => {
                        match index {
                            od::HEARTBEAT_TIME => self.schedule_heartbeat(now),
                            od::CONSUMER_HEARTBEAT_TIME => self.consumer_arm(now),
                            od::CONTROLWORD | od::TARGET_TORQUE | od::MODES_OF_OPERATION => {
                                self.refresh();
                                if index == od::CONTROLWORD {
                                    self.apply_controlword(out);
                                } else {
                                    self.apply_torque();
                                }
                            }
                            _ => {}
                        }
                        SdoResponse::DownloadAck { index, sub }
                    }
                    Err(code) => SdoResponse::Abort { index, sub, code },
                }
            }
        };
        self.counters.sdo_requests += 1;
        if matches!(reply, SdoResponse::Abort { .. }) {
            self.counters.sdo_aborts_sent += 1;
        }
        out.push(cob::frame(cob::COB_SDO_TX + self.cfg.node_id as u16, &reply.encode()));
    }
}
