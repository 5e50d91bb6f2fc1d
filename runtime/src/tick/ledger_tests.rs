//! Every rule of the ledger, table-driven where a table says it best.

use super::*;

fn set(v: &[usize]) -> AgentSet {
    v.iter().copied().collect()
}

/// Lateness past `hold` misses in a row is a latched fault.
fn latched(hold: u32) -> Option<HoldPolicy> {
    Some(HoldPolicy { hold_ticks: hold, readmit: Readmit::Latched })
}

/// Lateness past `hold` misses puts an agent out until `run` answers in time in a row.
fn readmit(hold: u32, run: u32) -> Option<HoldPolicy> {
    Some(HoldPolicy { hold_ticks: hold, readmit: Readmit::AfterInTime(run) })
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
    assert_eq!(v, Verdict { tick: 5, safe: set(&[1]), apply: set(&[0, 2]), out: set(&[1]), faulted: set(&[1]) });
    assert_eq!(l.answered(), AgentSet::EMPTY);
    assert_eq!(l.release(6).apply, AgentSet::EMPTY);
}

#[test]
fn latched_policy_faults_past_the_hold_budget_and_an_answer_resets_the_run() {
    // Per tick: which of agent 0's answers are in; two misses are held, the third faults.
    let pattern = [false, false, true, false, false, false];
    let mut l = TickLedger::new(1).unwrap();
    let mut faulted_at = None;
    for (k, &in_time) in pattern.iter().enumerate() {
        if in_time {
            l.offer(0, k as u64, k as u64, 5, Some(10));
        }
        let r = l.deadline(k as u64, latched(2), |_| true);
        assert_eq!(r.missed.contains(0), !in_time && faulted_at.is_none(), "tick {k}");
        if r.faulted.contains(0) {
            faulted_at = Some(k);
        }
        l.release(k as u64 + 1);
    }
    assert_eq!(faulted_at, Some(5));
    assert_eq!(l.fault_of(0), Some(Fault { tick: 5, cause: FaultCause::Misses(3) }));
    assert_eq!(l.counts(0).misses, 5);
}

#[test]
fn a_missing_dead_process_is_faulted_at_once() {
    let mut l = TickLedger::new(2).unwrap();
    l.offer(1, 0, 0, 7, Some(10));
    let mut asked = Vec::new();
    let r = l.deadline(0, latched(1000), |i| {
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
    assert_eq!(l.counts(0).misses, 500);
    // The grace over, the run so far counts.
    assert!(l.deadline(500, latched(2), |_| true).faulted.contains(0));
}

#[test]
fn faulted_agents_are_neither_counted_nor_timed() {
    let mut l = TickLedger::new(2).unwrap();
    l.fault(0, 1, FaultCause::Silent);
    l.offer(0, 1, 1, 99, Some(100));
    let r = l.deadline(1, latched(0), |_| true);
    assert_eq!(r.missed, set(&[1]));
    assert_eq!(r.last_stamp, None, "a faulted agent's answer does not time the tick");
    assert_eq!(l.counts(0).misses, 0);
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

/// Runs agent 0 of a one-agent ledger through `pattern` (answer in time or not, per tick)
/// and returns, per tick, whether it was out at the release that followed.
fn outs(policy: Option<HoldPolicy>, pattern: &[bool]) -> (Vec<bool>, TickLedger) {
    let mut l = TickLedger::new(1).unwrap();
    let mut out = Vec::new();
    for (k, &in_time) in pattern.iter().enumerate() {
        let k = k as u64;
        if in_time {
            // Taken, unless the agent is faulted (nothing of it is taken any more).
            assert!(l.offer(0, k, k, 5, Some(10)) != l.fault_of(0).is_some());
        }
        l.deadline(k, policy, |_| true);
        out.push(l.release(k + 1).safe.contains(0));
    }
    (out, l)
}

#[test]
fn past_the_hold_budget_an_agent_is_out_then_readmitted_after_a_run_in_time() {
    // Hold 2 misses, re-admit after 3 answers in time in a row.
    let (t, f) = (true, false);
    let pattern = [t, f, f, f, t, t, f, t, t, t, t];
    // Back in at the release after the third answer in time, still safe for that one tick.
    let expect = [f, f, f, t, t, t, t, t, t, t, f];
    let (out, l) = outs(readmit(2, 3), &pattern);
    assert_eq!(out, expect, "a miss during the run in time restarts it");
    assert_eq!(l.fault_of(0), None, "out for lateness is not a fault");
    assert_eq!(l.counts(0), AgentCounts { misses: 4, late: 0, benched: 1, readmitted: 1, paused: 0 });
}

#[test]
fn an_agent_out_applies_nothing_but_its_answers_count_toward_re_admission() {
    let mut l = TickLedger::new(2).unwrap();
    l.deadline(0, readmit(0, 2), |_| true);
    assert_eq!(l.benched(), set(&[0, 1]));
    l.offer(0, 1, 1, 1, Some(10));
    let r = l.deadline(1, readmit(0, 2), |_| true);
    assert!(r.readmitted.is_empty());
    assert_eq!(l.release(2), Verdict { tick: 2, safe: set(&[0, 1]), apply: AgentSet::EMPTY, out: set(&[0, 1]), faulted: AgentSet::EMPTY });
    l.offer(0, 2, 2, 1, Some(10));
    let r = l.deadline(2, readmit(0, 2), |_| true);
    assert_eq!(r.readmitted, set(&[0]));
    // In again (everyone computes with it in from this tick), but its answer computed while
    // it was out does not apply: safe for this one tick.
    let v = l.release(3);
    assert_eq!((v.safe, v.apply, v.out), (set(&[0, 1]), AgentSet::EMPTY, set(&[1])));
    l.offer(0, 3, 3, 1, Some(10));
    l.deadline(3, readmit(0, 2), |_| true);
    assert_eq!(l.release(4), Verdict { tick: 4, safe: set(&[1]), apply: set(&[0]), out: set(&[1]), faulted: AgentSet::EMPTY });
}

#[test]
fn hold_budget_boundaries() {
    // (hold, misses in a row, out after them)
    let cases: &[(u32, usize, bool)] = &[(0, 1, true), (1, 1, false), (1, 2, true), (50, 50, false), (50, 51, true)];
    for &(hold, misses, out) in cases {
        let (o, _) = outs(readmit(hold, 1), &vec![false; misses]);
        assert_eq!(o.last().copied(), Some(out), "hold {hold}, {misses} misses");
    }
}

#[test]
fn the_grace_holds_everyone_and_puts_no_one_out() {
    let (out, l) = outs(None, &[false; 300]);
    assert!(out.iter().all(|&o| !o));
    assert_eq!(l.counts(0).benched, 0);
}

#[test]
fn a_latched_policy_never_readmits() {
    let (t, f) = (true, false);
    let (out, l) = outs(latched(1), &[f, f, t, t, t, t]);
    assert_eq!(out, [f, t, t, t, t, t]);
    assert_eq!(l.fault_of(0), Some(Fault { tick: 1, cause: FaultCause::Misses(2) }));
}

#[test]
fn death_while_out_is_still_a_fault() {
    let mut l = TickLedger::new(1).unwrap();
    l.deadline(0, readmit(0, 5), |_| true);
    assert_eq!(l.benched(), set(&[0]));
    let r = l.deadline(1, readmit(0, 5), |_| false);
    assert_eq!(r.faulted, set(&[0]));
    assert_eq!(l.fault_of(0).map(|f| f.cause), Some(FaultCause::Exited));
    assert_eq!(l.release(2).safe, set(&[0]));
}

#[test]
fn late_answers_are_counted_never_taken() {
    let mut l = TickLedger::new(2).unwrap();
    assert!(!l.offer(0, 4, 4, 11, Some(10)), "stamped after its cutoff");
    assert!(!l.offer(0, 3, 4, 1, Some(10)), "an answer to an older tick");
    assert!(!l.offer(1, 5, 4, 1, Some(10)), "a newer tick is early, not late");
    assert!(!l.offer(7, 3, 4, 1, Some(10)), "no such agent: not counted anywhere");
    assert_eq!((l.counts(0).late, l.counts(1).late), (2, 0));
    assert_eq!(l.counts(7), AgentCounts::default());
    l.fault(1, 4, FaultCause::Exited);
    assert!(!l.offer(1, 3, 4, 1, Some(10)));
    assert_eq!(l.counts(1).late, 0, "a faulted agent's answers are not counted");
}

#[test]
fn a_halt_for_good_faults_even_from_a_late_answer() {
    // (answers, taken in time, faulted); dated at the tick being collected when it was seen.
    for (answers, in_time, faulted) in [(7u64, true, true), (7, false, true), (6, false, true), (8, false, false)] {
        let mut l = TickLedger::new(2).unwrap();
        if in_time {
            assert!(l.offer(1, answers, 7, 1, Some(10)));
        }
        assert_eq!(l.halt(1, answers, 7, 1, true), faulted, "answers {answers}");
        assert_eq!(l.fault_of(1), faulted.then_some(Fault { tick: 7, cause: FaultCause::Halted(1) }));
        assert_eq!(l.release(8).safe.contains(1), faulted);
    }
}

#[test]
fn everyone_out_and_pausing_comes_back_together() {
    // A plant stall: every agent misses past the budget; then each answers in time, but with
    // a pause (its partners are out). A pause is an answer in time: all are re-admitted.
    let mut l = TickLedger::new(3).unwrap();
    for k in 0..3 {
        l.deadline(k, readmit(1, 2), |_| true);
        l.release(k + 1);
    }
    assert_eq!(l.benched(), set(&[0, 1, 2]));
    for k in 3..5 {
        for a in 0..3 {
            assert!(l.offer(a, k, k, 1, Some(10)));
            l.halt(a as usize, k, k, 3, false);
        }
        l.deadline(k, readmit(1, 2), |_| true);
        let v = l.release(k + 1);
        assert_eq!(v.safe, set(&[0, 1, 2]), "tick {k}");
        assert_eq!(v.out.is_empty(), k == 4, "tick {k}: back in after two answers in time");
    }
    for a in 0..3 {
        l.offer(a, 5, 5, 1, Some(10));
    }
    l.deadline(5, readmit(1, 2), |_| true);
    assert_eq!(l.release(6).apply, set(&[0, 1, 2]), "commands apply again");
    assert!(l.faulted().is_empty());
}

#[test]
fn a_halt_for_good_from_an_agent_out_for_lateness_faults_it() {
    let mut l = TickLedger::new(1).unwrap();
    l.deadline(0, readmit(0, 5), |_| true);
    assert_eq!(l.benched(), set(&[0]));
    // Its devices faulted (code 2): for good, whatever its lateness.
    assert!(l.halt(0, 1, 1, 2, true));
    assert_eq!(l.fault_of(0), Some(Fault { tick: 1, cause: FaultCause::Halted(2) }));
}

#[test]
fn a_pause_makes_safe_for_one_tick_and_stays_in() {
    let mut l = TickLedger::new(2).unwrap();
    for a in 0..2 {
        assert!(l.offer(a, 4, 4, 1, Some(10)));
    }
    assert!(!l.halt(1, 4, 4, 3, false));
    l.deadline(4, readmit(0, 1), |_| true);
    let v = l.release(5);
    assert_eq!((v.safe, v.apply, v.out, v.faulted), (set(&[1]), set(&[0]), AgentSet::EMPTY, AgentSet::EMPTY));
    assert_eq!(l.counts(1).misses, 0, "a pause is an answer in time");
    assert_eq!(l.counts(1).paused, 1);
    // The next answer is a command again: it applies.
    for a in 0..2 {
        l.offer(a, 5, 5, 1, Some(10));
    }
    l.deadline(5, readmit(0, 1), |_| true);
    assert_eq!(l.release(6).apply, set(&[0, 1]));
    // A late pause is not taken and changes nothing (the miss holds the previous command).
    assert!(!l.halt(0, 5, 6, 3, false));
    assert_eq!(l.release(7).safe, AgentSet::EMPTY);
}
