//! Fixed-step RK4 over the whole collective, and the end-of-period projection that removes
//! the pin drift the integrator leaves (position, then velocity, in the kinetic-energy metric).

use super::config::{CollectiveConfig, PayloadState};
use super::evaluate::{evaluate, AgentRate, AgentScratch, PayloadRate};
use super::pins::{self, PinRow};
use super::state::{AgentWork, CollectiveState};
use super::PlantFault;
use crate::wmm::{positions, s_matrix, WmmState};
use nalgebra::{Matrix3, Vector3, Vector4};

/// Working memory sized once for N robots.
#[derive(Debug, Clone)]
pub struct Workspace {
    pub scratch: Vec<AgentScratch>,
    pub pins: Vec<PinRow>,
    pub rates: Vec<AgentRate>,
    /// Weighted sum of the RK4 stage rates.
    sum: Vec<AgentRate>,
    start: Vec<WmmState>,
    start_work: Vec<AgentWork>,
    stage: Vec<WmmState>,
}

impl Workspace {
    pub fn new(n: usize) -> Self {
        let zero = WmmState::at_rest(0.0, 0.0, 0.0, 0.0, 0.0);
        Workspace {
            scratch: vec![AgentScratch::default(); n],
            pins: vec![PinRow::default(); n],
            rates: vec![AgentRate::default(); n],
            sum: vec![AgentRate::default(); n],
            start: vec![zero; n],
            start_work: vec![AgentWork::default(); n],
            stage: vec![zero; n],
        }
    }
}

fn advance(s: &WmmState, r: &AgentRate, h: f64) -> WmmState {
    WmmState { q: s.q + r.qd * h, zd: s.zd + r.zdd * h }
}

fn advance_payload(p: &PayloadState, r: &PayloadRate, h: f64) -> PayloadState {
    PayloadState { pose: p.pose + r.velocity * h, velocity: p.velocity + r.acceleration * h }
}

fn accumulate(sum: &mut AgentRate, r: &AgentRate, weight: f64) {
    sum.qd += r.qd * weight;
    sum.zdd += r.zdd * weight;
    sum.actuator_power += r.actuator_power * weight;
    sum.friction_power += r.friction_power * weight;
}

/// One classical RK4 step of length `h` with the torques held.
pub fn rk4_substep(
    config: &CollectiveConfig,
    state: &mut CollectiveState,
    torques: &[Vector4<f64>],
    w: &mut Workspace,
    h: f64,
) -> Result<(), PlantFault> {
    const NODE: [f64; 4] = [0.0, 0.5, 0.5, 1.0];
    const WEIGHT: [f64; 4] = [1.0 / 6.0, 2.0 / 6.0, 2.0 / 6.0, 1.0 / 6.0];
    w.start.copy_from_slice(&state.agents);
    w.stage.copy_from_slice(&state.agents);
    w.start_work.copy_from_slice(&state.work);
    let start_payload = state.payload;
    let mut stage_payload = state.payload;
    let mut payload_sum = PayloadRate::default();
    for s in w.sum.iter_mut() {
        *s = AgentRate::default();
    }
    for stage in 0..4 {
        let pr = evaluate(config, &w.stage, stage_payload.as_ref(), torques, &mut w.scratch, &mut w.pins, &mut w.rates)?;
        for (sum, r) in w.sum.iter_mut().zip(&w.rates) {
            accumulate(sum, r, WEIGHT[stage]);
        }
        if let Some(pr) = &pr {
            payload_sum.velocity += pr.velocity * WEIGHT[stage];
            payload_sum.acceleration += pr.acceleration * WEIGHT[stage];
        }
        if stage < 3 {
            let a = NODE[stage + 1] * h;
            for ((dst, s), r) in w.stage.iter_mut().zip(&w.start).zip(&w.rates) {
                *dst = advance(s, r, a);
            }
            if let (Some(p0), Some(pr)) = (&start_payload, &pr) {
                stage_payload = Some(advance_payload(p0, pr, a));
            }
        }
    }
    for (i, (s, r)) in w.start.iter().zip(&w.sum).enumerate() {
        state.agents[i] = advance(s, r, h);
        state.work[i].actuator = w.start_work[i].actuator + r.actuator_power * h;
        state.work[i].friction = w.start_work[i].friction + r.friction_power * h;
    }
    if let Some(p0) = &start_payload {
        state.payload = Some(advance_payload(p0, &payload_sum, h));
    }
    Ok(())
}

/// Projects positions, then velocities, onto the pins, using the pin rows of the evaluation
/// just made at this state. Returns (drift before, gap after, velocity gap after).
///
/// Both solves are the pin system with a different right-hand side: the smallest correction
/// in the kinetic-energy metric (robots and payload together) that closes the pins to first
/// order. Robot corrections go through `S(q)`, so they never violate the rolling constraints.
pub fn project_pins(
    config: &CollectiveConfig,
    agents: &mut [WmmState],
    payload: &mut PayloadState,
    w: &mut Workspace,
    mass: &Matrix3<f64>,
) -> Result<(f64, f64, f64), PlantFault> {
    let pl = config.payload.as_ref().expect("projection needs a payload");
    let origin = nalgebra::Vector2::new(payload.pose.x, payload.pose.y);
    let mut drift: f64 = 0.0;
    for (s, pin) in w.scratch.iter().zip(w.pins.iter_mut()) {
        let gap = s.ee - (origin + s.lever);
        drift = drift.max(gap.norm());
        pin.c = -gap;
    }
    let dx = pins::solve(&mut w.pins, mass, &Vector3::zeros()).ok_or(PlantFault::SingularPayload)?;
    for (i, (a, pin)) in agents.iter_mut().zip(&w.pins).enumerate() {
        let dz = pin.y * pin.force;
        a.q += s_matrix(&config.agents[i], &a.q) * dz;
    }
    payload.pose += dx;

    for (s, pin) in w.scratch.iter().zip(w.pins.iter_mut()) {
        pin.c = -(s.ee_velocity - pin.g * payload.velocity);
    }
    let dv = pins::solve(&mut w.pins, mass, &Vector3::zeros()).ok_or(PlantFault::SingularPayload)?;
    let mut vel_residual: f64 = 0.0;
    for (a, (s, pin)) in agents.iter_mut().zip(w.scratch.iter().zip(&w.pins)) {
        a.zd += pin.y * pin.force;
        vel_residual = vel_residual.max((s.jacobian * a.zd - pin.g * (payload.velocity + dv)).norm());
    }
    payload.velocity += dv;

    let mut residual: f64 = 0.0;
    for (i, a) in agents.iter().enumerate() {
        let ee = positions(&config.agents[i], &a.q).ee;
        residual = residual.max((ee - payload.point(&pl.grasp[i])).norm());
    }
    Ok((drift, residual, vel_residual))
}
