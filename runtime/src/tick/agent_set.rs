//! A set of agents by index, as the tick message carries it: one bit per agent. A run has at
//! most [`AgentSet::CAPACITY`] agents; scenarios with more are refused when they are loaded.

/// Agents `0 … CAPACITY−1`, one bit each.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
pub struct AgentSet(u64);

impl AgentSet {
    /// The most agents one run may have (the tick message's masks are 64 bits wide).
    pub const CAPACITY: usize = 64;
    pub const EMPTY: AgentSet = AgentSet(0);

    /// The set whose bit `i` is bit `i` of `bits` (as read from a message).
    pub const fn from_bits(bits: u64) -> Self {
        AgentSet(bits)
    }

    /// The bits to put in a message.
    pub const fn bits(self) -> u64 {
        self.0
    }

    /// Agents `0 … n−1` (`n` is at most [`Self::CAPACITY`]).
    pub fn first(n: usize) -> Self {
        debug_assert!(n <= Self::CAPACITY);
        match n {
            0 => AgentSet(0),
            n if n >= Self::CAPACITY => AgentSet(u64::MAX),
            n => AgentSet((1u64 << n) - 1),
        }
    }

    /// A single agent.
    pub fn only(i: usize) -> Self {
        let mut s = Self::EMPTY;
        s.insert(i);
        s
    }

    /// `false` for any index beyond the capacity (no such agent can exist).
    pub const fn contains(self, i: usize) -> bool {
        i < Self::CAPACITY && self.0 & (1u64 << i) != 0
    }

    /// Adds agent `i`. Indices beyond the capacity cannot occur (the agent count is checked
    /// at load) and are ignored rather than folded onto another agent's bit.
    pub fn insert(&mut self, i: usize) {
        debug_assert!(i < Self::CAPACITY, "agent {i} beyond the capacity of an AgentSet");
        if i < Self::CAPACITY {
            self.0 |= 1u64 << i;
        }
    }

    pub fn remove(&mut self, i: usize) {
        if i < Self::CAPACITY {
            self.0 &= !(1u64 << i);
        }
    }

    pub const fn union(self, other: AgentSet) -> AgentSet {
        AgentSet(self.0 | other.0)
    }

    pub const fn intersection(self, other: AgentSet) -> AgentSet {
        AgentSet(self.0 & other.0)
    }

    /// The agents of `self` that are not in `other`.
    pub const fn minus(self, other: AgentSet) -> AgentSet {
        AgentSet(self.0 & !other.0)
    }

    pub const fn is_superset(self, other: AgentSet) -> bool {
        other.0 & !self.0 == 0
    }

    pub const fn is_empty(self) -> bool {
        self.0 == 0
    }

    pub const fn len(self) -> usize {
        self.0.count_ones() as usize
    }

    /// The members in increasing order.
    pub fn iter(self) -> impl Iterator<Item = usize> {
        (0..Self::CAPACITY).filter(move |&i| self.contains(i))
    }
}

impl FromIterator<usize> for AgentSet {
    fn from_iter<I: IntoIterator<Item = usize>>(iter: I) -> Self {
        let mut s = AgentSet::EMPTY;
        for i in iter {
            s.insert(i);
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_index_has_its_own_bit() {
        // Agents 62, 63 must not share a bit (they did with `1 << i.min(63)`).
        let s: AgentSet = [0, 5, 62, 63].into_iter().collect();
        assert_eq!(s.len(), 4);
        assert!(s.contains(62) && s.contains(63) && !s.contains(61));
        assert!(!s.contains(64) && !s.contains(1000));
        assert_eq!(s.iter().collect::<Vec<_>>(), vec![0, 5, 62, 63]);
    }

    #[test]
    fn first_n_covers_exactly_n() {
        assert_eq!(AgentSet::first(0), AgentSet::EMPTY);
        assert_eq!(AgentSet::first(3).bits(), 0b111);
        assert_eq!(AgentSet::first(64).len(), 64);
        assert_eq!(AgentSet::first(63).len(), 63);
    }

    #[test]
    fn set_algebra() {
        let a: AgentSet = [1, 2, 3].into_iter().collect();
        let b: AgentSet = [2, 4].into_iter().collect();
        assert_eq!(a.union(b).iter().collect::<Vec<_>>(), vec![1, 2, 3, 4]);
        assert_eq!(a.intersection(b), AgentSet::only(2));
        assert_eq!(a.minus(b).iter().collect::<Vec<_>>(), vec![1, 3]);
        assert!(a.is_superset(AgentSet::only(3)) && !a.is_superset(b));
        assert!(a.is_superset(AgentSet::EMPTY));
        let mut c = a;
        c.remove(2);
        c.remove(99);
        assert_eq!(c.iter().collect::<Vec<_>>(), vec![1, 3]);
        assert_eq!(AgentSet::from_bits(a.bits()), a);
    }
}
