//! A role's side of a tick: of the answers (commands, publications) of tick `k−1` it receives,
//! it uses exactly those the scheduler declared in, so every process applies the same set
//! whatever order samples reach it in; an agent held safe has nothing applied. Pure.

use super::agent_set::AgentSet;

/// What a role does with one agent's actuators at one tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Applied<T> {
    /// Apply this answer (of the previous tick).
    Fresh(T),
    /// Keep the previous command.
    Held,
    /// Put the actuators into their safe state.
    Safe,
}

/// What one role takes in for one released tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Intake {
    tick: u64,
    apply: AgentSet,
    safe: AgentSet,
    have: AgentSet,
}

impl Intake {
    /// Tick `tick` as released: answers of `apply` are to be used, agents of `safe` are held safe.
    pub fn new(tick: u64, apply: AgentSet, safe: AgentSet) -> Self {
        Intake { tick, apply, safe, have: AgentSet::EMPTY }
    }

    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// `true` when an answer of `agent` to tick `answers` belongs to this tick (it answers
    /// `tick − 1`); it is then counted as arrived. The caller keeps the newest such answer.
    pub fn offer(&mut self, agent: usize, answers: u64) -> bool {
        if agent >= AgentSet::CAPACITY || answers.checked_add(1) != Some(self.tick) {
            return false;
        }
        self.have.insert(agent);
        true
    }

    /// Counts `agent`'s answer as arrived, for a caller with its own rule of what arrived.
    pub fn arrived(&mut self, agent: usize) {
        self.have.insert(agent);
    }

    /// Every answer to be used by the agents of `among` has arrived (then waiting is over).
    pub fn complete(&self, among: AgentSet) -> bool {
        self.have.is_superset(self.apply.intersection(among))
    }

    /// Agent `i`'s answer is to be used this tick, if it arrived (drop any other).
    pub fn applies(&self, i: usize) -> bool {
        self.apply.contains(i)
    }

    /// What becomes of agent `i`'s actuators this tick, given the answer that `arrived` for it
    /// (if any): the safe state overrules everything; an answer the scheduler declared in is
    /// applied; anything else — nothing arrived, or an answer the scheduler did not count —
    /// holds the previous command (zero-order hold).
    pub fn apply<T>(&self, i: usize, arrived: Option<T>) -> Applied<T> {
        match arrived {
            _ if self.safe(i) => Applied::Safe,
            Some(a) if self.applies(i) => Applied::Fresh(a),
            _ => Applied::Held,
        }
    }

    /// Agent `i` is held in its safe state.
    pub fn safe(&self, i: usize) -> bool {
        self.safe.contains(i)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn set(v: &[usize]) -> AgentSet {
        v.iter().copied().collect()
    }

    #[test]
    fn only_answers_to_the_previous_tick_are_taken() {
        let mut i = Intake::new(5, set(&[0, 1]), AgentSet::EMPTY);
        assert!(!i.offer(0, 5));
        assert!(!i.offer(0, 3));
        assert!(i.offer(0, 4));
        assert!(!i.offer(64, 4), "beyond any run");
        let mut zero = Intake::new(0, AgentSet::EMPTY, AgentSet::EMPTY);
        assert!(!zero.offer(0, u64::MAX), "tick 0 answers nothing, and no wrap-around");
    }

    #[test]
    fn complete_when_every_declared_answer_of_interest_arrived() {
        // (apply, arrived, among, complete)
        type Case<'a> = (&'a [usize], &'a [usize], &'a [usize], bool);
        let cases: &[Case] = &[
            (&[0, 1], &[0, 1], &[0, 1, 2], true),
            (&[0, 1], &[0], &[0, 1, 2], false),
            (&[0, 1], &[0], &[0], true),        // an IO process serving agent 0 only
            (&[], &[], &[0, 1], true),          // nothing declared in: nothing to wait for
            (&[1], &[0, 2], &[0, 1, 2], false), // arrivals the scheduler did not declare do not count
        ];
        for &(apply, arrived, among, complete) in cases {
            let mut i = Intake::new(9, set(apply), AgentSet::EMPTY);
            for &a in arrived {
                i.offer(a, 8);
            }
            assert_eq!(i.complete(set(among)), complete, "apply {apply:?} arrived {arrived:?} among {among:?}");
        }
    }

    #[test]
    fn undeclared_answers_do_not_apply_and_safe_overrules() {
        let mut i = Intake::new(3, set(&[0, 2]), set(&[2]));
        for a in 0..3 {
            i.offer(a, 2);
        }
        assert!(i.applies(0) && !i.applies(1) && i.applies(2));
        assert_eq!(i.apply(0, Some(())), Applied::Fresh(()));
        assert_eq!(i.apply(1, Some(())), Applied::Held, "arrived but not declared in by the scheduler");
        assert_eq!(i.apply(2, Some(())), Applied::Safe, "declared in but held safe");
        assert!(i.safe(2) && !i.safe(0));
    }

    #[test]
    fn apply_is_fresh_held_or_safe() {
        // (declared in, held safe, arrived, outcome)
        let cases: &[(bool, bool, bool, Applied<u8>)] = &[
            (true, false, true, Applied::Fresh(7)),
            (true, false, false, Applied::Held), // declared in but not here (yet): hold
            (false, false, true, Applied::Held), // here but not declared in: never applied
            (false, false, false, Applied::Held),
            (false, true, false, Applied::Safe),
            (true, true, true, Applied::Safe), // the safe state overrules everything
        ];
        for &(declared, safe, arrived, outcome) in cases {
            let apply = if declared { AgentSet::only(0) } else { AgentSet::EMPTY };
            let held_safe = if safe { AgentSet::only(0) } else { AgentSet::EMPTY };
            let i = Intake::new(2, apply, held_safe);
            assert_eq!(i.apply(0, arrived.then_some(7u8)), outcome, "declared {declared} safe {safe} arrived {arrived}");
        }
    }
}
