//! Every rule of the ledger, table-driven where a table says it best.

use super::*;

fn set(v: &[usize]) -> AgentSet {
    v.iter().copied().collect()
}

#[test]
fn offer_takes_one_in_time_answer_per_agent_for_the_tick_collected() {
    // (agent, answers, stamp, taken) with collecting = 4, cutoff = 100, agents = 3.
    let cases: &[(u32, u64, u64, bool)] = &[
        (0, 4, 50, true),   // in time
        (0, 4, 60, false),  // a second answer of the same agent
        (1, 3, 50, false),  // an older tick
        (1, 5, 50, false),  // a newer tick (cannot be applied yet)
        (1, 4, 101, false), // stamped after the release it had to precede: late
        (1, 4, 100, true),  // stamped exactly at the cutoff: in time
        (3, 4, 10, false),  // no such agent
        (u32::MAX, 4, 10, false),
    ];
    let mut l = TickLedger::new(3).unwrap();
    for &(agent, answers, stamp, taken) in cases {
        assert_eq!(l.offer(agent, answers, 4, stamp, Some(100)), taken, "agent {agent}, tick {answers}, stamp {stamp}");
    }
    assert_eq!(l.answered(), set(&[0, 1]));
    assert_eq!(l.last_stamp(), Some(100));
}

#[test]
fn lockstep_has_no_cutoff() {
    let mut l = TickLedger::new(1).unwrap();
    assert!(l.offer(0, 7, 7, u64::MAX, None));
}

#[test]
fn arrival_order_does_not_change_the_verdict() {
    let answers = [(2u32, 30u64), (0, 10), (1, 20)];
    let mut verdicts = Vec::new();
    for order in [[0, 1, 2], [2, 1, 0], [1, 0, 2]] {
        let mut l = TickLedger::new(3).unwrap();
        for &j in &order {
            let (a, s) = answers[j];
            assert!(l.offer(a, 0, 0, s, None));
        }
        verdicts.push((l.last_stamp(), l.release(1)));
    }
    assert!(verdicts.windows(2).all(|w| w[0] == w[1]));
    assert_eq!(verdicts[0].1.apply, set(&[0, 1, 2]));
}

#[test]
fn tick_zero_applies_nothing() {
    let mut l = TickLedger::new(2).unwrap();
    l.offer(0, 0, 0, 1, None);
    let v = l.release(0);
    assert_eq!(v.apply, AgentSet::EMPTY);
    assert_eq!(v.safe, AgentSet::EMPTY);
}

#[test]
fn release_applies_what_is_in_except_the_faulted_then_starts_afresh() {
    let mut l = TickLedger::new(3).unwrap();
    for a in 0..3 {
        l.offer(a, 4, 4, 1, None);
    }
    l.fault(1, 4, FaultCause::Exited);
    let v = l.release(5);
    assert_eq!(v, Verdict { tick: 5, safe: set(&[1]), apply: set(&[0, 2]) });
    assert_eq!(l.answered(), AgentSet::EMPTY);
    assert_eq!(l.release(6).apply, AgentSet::EMPTY);
}

#[test]
fn misses_fault_after_a_run_and_an_answer_resets_the_run() {
    // Per tick: which of agent 0's answers are in; fault_after = 3.
    let pattern = [false, false, true, false, false, false];
    let mut l = TickLedger::new(1).unwrap();
    let mut faulted_at = None;
    for (k, &in_time) in pattern.iter().enumerate() {
        if in_time {
            l.offer(0, k as u64, k as u64, 5, Some(10));
        }
        let r = l.deadline(k as u64, Some(3), |_| true);
        assert_eq!(r.missed.contains(0), !in_time && faulted_at.is_none(), "tick {k}");
        if r.faulted.contains(0) {
            faulted_at = Some(k);
        }
        l.release(k as u64 + 1);
    }
    assert_eq!(faulted_at, Some(5));
    assert_eq!(l.fault_of(0), Some(Fault { tick: 5, cause: FaultCause::Misses(3) }));
    assert_eq!(l.misses(0), 5);
}

#[test]
fn a_missing_dead_process_is_faulted_at_once() {
    let mut l = TickLedger::new(2).unwrap();
    l.offer(1, 0, 0, 7, Some(10));
    let mut asked = Vec::new();
    let r = l.deadline(0, Some(1000), |i| {
        asked.push(i);
        false
    });
    // Only the agent that missed is asked about its process.
    assert_eq!(asked, vec![0]);
    assert_eq!(r.faulted, set(&[0]));
    assert_eq!(l.fault_of(0), Some(Fault { tick: 0, cause: FaultCause::Exited }));
    assert_eq!(r.last_stamp, Some(7));
}

#[test]
fn the_grace_counts_misses_but_never_faults() {
    let mut l = TickLedger::new(1).unwrap();
    for k in 0..500 {
        let r = l.deadline(k, None, |_| true);
        assert!(r.faulted.is_empty());
    }
    assert_eq!(l.misses(0), 500);
    // The grace over, the run so far counts.
    assert!(l.deadline(500, Some(3), |_| true).faulted.contains(0));
}

#[test]
fn faulted_agents_are_neither_counted_nor_timed() {
    let mut l = TickLedger::new(2).unwrap();
    l.fault(0, 1, FaultCause::Silent);
    l.offer(0, 1, 1, 99, Some(100));
    let r = l.deadline(1, Some(1), |_| true);
    assert_eq!(r.missed, set(&[1]));
    assert_eq!(r.last_stamp, None, "a faulted agent's answer does not time the tick");
    assert_eq!(l.misses(0), 0);
}

#[test]
fn the_first_fault_latches() {
    let mut l = TickLedger::new(1).unwrap();
    assert!(l.fault(0, 3, FaultCause::Misses(3)));
    assert!(!l.fault(0, 9, FaultCause::Exited));
    assert!(!l.fault(5, 9, FaultCause::Exited), "no such agent");
    assert_eq!(l.fault_of(0), Some(Fault { tick: 3, cause: FaultCause::Misses(3) }));
    assert_eq!(l.faulted(), set(&[0]));
}

#[test]
fn lockstep_pending_is_the_live_agents_not_yet_in() {
    let mut l = TickLedger::new(4).unwrap();
    assert_eq!(l.pending(), set(&[0, 1, 2, 3]));
    l.offer(2, 8, 8, 1, None);
    l.fault(3, 8, FaultCause::Exited);
    assert_eq!(l.pending(), set(&[0, 1]));
    l.offer(0, 8, 8, 2, None);
    l.offer(1, 8, 8, 3, None);
    assert!(l.pending().is_empty());
    // An agent faulted after answering: its answer is in but does not apply.
    l.fault(1, 8, FaultCause::Silent);
    assert_eq!(l.release(9).apply, set(&[0, 2]));
}

#[test]
fn more_agents_than_bits_are_refused() {
    assert!(TickLedger::new(64).is_ok());
    let e = TickLedger::new(65).unwrap_err();
    assert_eq!(e.to_string(), "65 agents: a run has at most 64 (one bit each in the tick message)");
}

#[test]
fn silence_faults_only_the_pending_and_only_past_the_limit() {
    // (waited, limit, faulted)
    let cases: &[(u64, u64, bool)] = &[(0, 10, false), (10, 10, false), (11, 10, true), (u64::MAX, 10, true)];
    for &(waited, limit, faulted) in cases {
        let mut l = TickLedger::new(3).unwrap();
        l.offer(0, 5, 5, 1, None); // agent 0 answered: it is not silent, whoever else is
        l.fault(2, 1, FaultCause::Exited);
        let s = l.fault_silent(5, waited, limit);
        assert_eq!(s.contains(1), faulted, "waited {waited} of {limit}");
        assert!(!s.contains(0) && !s.contains(2));
        assert_eq!(l.fault_of(1).is_some(), faulted);
        assert_eq!(l.fault_of(2).map(|f| f.cause), Some(FaultCause::Exited), "the first fault stays");
    }
}
