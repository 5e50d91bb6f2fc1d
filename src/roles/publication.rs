//! A controller's [`Publication`] in and out of its message form: the one codec for what
//! agents tell their neighbours (the control crate knows nothing of messages).

use cohort_agents::interface::Publication;
use cohort_msgs::PublicationMsg;

pub fn to_msg(p: &Publication) -> PublicationMsg {
    PublicationMsg {
        tick: p.tick,
        pose: p.pose,
        velocity: p.velocity,
        ee: p.ee,
        ee_velocity: p.ee_velocity,
        healthy: u32::from(p.healthy),
        _pad: 0,
    }
}

pub fn from_msg(p: &PublicationMsg) -> Publication {
    Publication { tick: p.tick, pose: p.pose, velocity: p.velocity, ee: p.ee, ee_velocity: p.ee_velocity, healthy: p.healthy != 0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn publications_round_trip() {
        let p =
            Publication { tick: 9, pose: [1.0, 2.0, 3.0], velocity: [4.0, 5.0], ee: [6.0, 7.0], ee_velocity: [8.0, 9.0], healthy: true };
        assert_eq!(from_msg(&to_msg(&p)), p);
    }
}
