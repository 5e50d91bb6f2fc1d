//! iceoryx2 plumbing: one configuration per run (its own prefix, so runs and tests in
//! parallel never meet), nodes with our own signal handling, and every publish–subscribe
//! service paired with an event service of the same name (a subscriber cannot wake a
//! WaitSet; the event can). Services are sized from the agent count.

use iceoryx2::config::Config;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::listener::ListenerWaitError;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use std::time::Duration;

pub type Svc = ipc::Service;
/// An event listener of a run (e.g. the supervisor's `ready`).
pub type EventListener = Listener<Svc>;

/// Event id a child sends on `ready` once its ports exist.
pub const READY: usize = 1;

/// Names and sizes of one run's services.
#[derive(Debug, Clone)]
pub struct RunIpc {
    pub prefix: String,
    pub agents: usize,
    config: Config,
}

/// A publisher with its paired notifier.
pub struct Outlet<T: std::fmt::Debug + ZeroCopySend + Copy + 'static> {
    pub publisher: Publisher<Svc, T, ()>,
    pub notifier: Notifier<Svc>,
}

/// A subscriber with its paired listener.
pub struct Inlet<T: std::fmt::Debug + ZeroCopySend + Copy + 'static> {
    pub subscriber: Subscriber<Svc, T, ()>,
    pub listener: Listener<Svc>,
}

/// An iceoryx2 call that failed: which one (or which service), and iceoryx2's own reason.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{what}: {detail}")]
pub struct IpcError {
    pub what: String,
    pub detail: String,
}

/// Role loops report at the CLI edge, as text.
impl From<IpcError> for String {
    fn from(e: IpcError) -> String {
        e.to_string()
    }
}

fn err(what: &str, e: impl std::fmt::Debug) -> IpcError {
    IpcError { what: what.to_string(), detail: format!("{e:?}") }
}

impl RunIpc {
    /// The run with iceoryx2 prefix `prefix` (e.g. `cohort_1234_5678_`) and `agents` agents.
    pub fn new(prefix: &str, agents: usize) -> Result<Self, IpcError> {
        let mut config = Config::default();
        config.global.prefix = FileName::new(prefix.as_bytes()).map_err(|e| err("iceoryx2 prefix", e))?;
        Ok(RunIpc { prefix: prefix.to_string(), agents, config })
    }

    pub fn config(&self) -> &Config {
        &self.config
    }

    /// Processes that may touch a service: every agent, the plant, the scheduler, io.
    fn max_nodes(&self) -> usize {
        self.agents + 4
    }

    pub fn node(&self, name: &str) -> Result<Node<Svc>, IpcError> {
        NodeBuilder::new()
            .name(&NodeName::new(name).map_err(|e| err("node name", e))?)
            .config(&self.config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Svc>()
            .map_err(|e| err("node", e))
    }

    /// Ticks a subscriber can fall behind by without losing one (8 s at 1 kHz; 40 bytes each).
    pub const TICK_QUEUE: usize = 8192;

    fn pubsub<T: std::fmt::Debug + ZeroCopySend + Copy + 'static>(
        &self,
        node: &Node<Svc>,
        name: &str,
    ) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<Svc, T, ()>, IpcError> {
        let tick = name == names::TICK;
        node.service_builder(&ServiceName::new(name).map_err(|e| err("service name", e))?)
            .publish_subscribe::<T>()
            .max_publishers(self.agents + 2)
            // The tick has two subscribers (the plant and the IO process); a few spare.
            .max_subscribers(if tick { 4 } else { self.agents + 4 })
            .max_nodes(self.max_nodes())
            .history_size(0)
            // Ticks must never be dropped: a plant stopped for up to TICK_QUEUE periods catches
            // up on every one (beyond, it counts the ticks it lost); for the rest only the
            // newest few matter.
            .subscriber_max_buffer_size(if tick { Self::TICK_QUEUE } else { 16 })
            .open_or_create()
            .map_err(|e| err(name, e))
    }

    fn event(&self, node: &Node<Svc>, name: &str) -> Result<iceoryx2::service::port_factory::event::PortFactory<Svc>, IpcError> {
        node.service_builder(&ServiceName::new(name).map_err(|e| err("service name", e))?)
            .event()
            .max_notifiers(self.agents + 4)
            .max_listeners(self.agents + 4)
            .max_nodes(self.max_nodes())
            .open_or_create()
            .map_err(|e| err(name, e))
    }

    pub fn outlet<T: std::fmt::Debug + ZeroCopySend + Copy + 'static>(&self, node: &Node<Svc>, name: &str) -> Result<Outlet<T>, IpcError> {
        let publisher = self.pubsub::<T>(node, name)?.publisher_builder().create().map_err(|e| err(name, e))?;
        let notifier = self.event(node, name)?.notifier_builder().create().map_err(|e| err(name, e))?;
        Ok(Outlet { publisher, notifier })
    }

    pub fn inlet<T: std::fmt::Debug + ZeroCopySend + Copy + 'static>(&self, node: &Node<Svc>, name: &str) -> Result<Inlet<T>, IpcError> {
        let subscriber = self.pubsub::<T>(node, name)?.subscriber_builder().create().map_err(|e| err(name, e))?;
        let listener = self.event(node, name)?.listener_builder().create().map_err(|e| err(name, e))?;
        Ok(Inlet { subscriber, listener })
    }

    /// Asks iceoryx2 which nodes of this run are dead and removes their stale resources;
    /// returns how many were found. Not for the tick loop: it allocates (about 1300 times).
    pub fn cleanup_dead_nodes(&self) -> usize {
        let mut dead = Vec::new();
        let _ = Node::<Svc>::list(&self.config, |state| {
            if let NodeState::Dead(d) = state {
                dead.push(d);
            }
            CallbackProgression::Continue
        });
        let n = dead.len();
        for d in dead {
            let _ = d.try_remove_stale_resources();
        }
        n
    }

    pub fn notifier(&self, node: &Node<Svc>, name: &str) -> Result<Notifier<Svc>, IpcError> {
        self.event(node, name)?.notifier_builder().create().map_err(|e| err(name, e))
    }

    pub fn listener(&self, node: &Node<Svc>, name: &str) -> Result<Listener<Svc>, IpcError> {
        self.event(node, name)?.listener_builder().create().map_err(|e| err(name, e))
    }
}

/// Service names of a run (the prefix already isolates runs).
pub mod names {
    pub const TICK: &str = "cohort/tick";
    pub const COMMAND: &str = "cohort/command";
    pub const PLANT: &str = "cohort/plant";
    pub const READY: &str = "cohort/ready";

    pub fn sensor(agent: usize) -> String {
        format!("cohort/sensor/{agent}")
    }
}

impl<T: std::fmt::Debug + ZeroCopySend + Copy + 'static> Outlet<T> {
    /// Loans a sample, zero-fills it in shared memory, lets `fill` write the fields in place,
    /// sends it and wakes the listeners. Our messages are plain data: all-zero is valid.
    pub fn send_with(&self, fill: impl FnOnce(&mut T)) -> Result<(), IpcError> {
        let mut sample = self.publisher.loan_uninit().map_err(|e| err("loan", e))?;
        // SAFETY: every message type is #[repr(C)] of integers and floats, for which the
        // all-zero bit pattern is a valid value; the pointer is the loaned payload.
        let mut sample = unsafe {
            sample.payload_mut().as_mut_ptr().write_bytes(0, 1);
            sample.assume_init()
        };
        fill(sample.payload_mut());
        sample.send().map_err(|e| err("send", e))?;
        self.notifier.notify().map_err(|e| err("notify", e))?;
        Ok(())
    }
}

impl<T: std::fmt::Debug + ZeroCopySend + Copy + 'static> Inlet<T> {
    /// Calls `each` for every sample waiting, oldest first. Never blocks.
    pub fn drain(&self, mut each: impl FnMut(&T)) -> Result<usize, IpcError> {
        let mut n = 0;
        while let Some(s) = self.subscriber.receive().map_err(|e| err("receive", e))? {
            each(s.payload());
            n += 1;
        }
        Ok(n)
    }

    /// Drains samples into `each` until `done(state)` or `budget` has passed, yielding the
    /// CPU between looks: a sample reaches its subscribers one after another, and the
    /// publisher may share this core. `true`: done.
    pub fn drain_until<S>(
        &self,
        state: &mut S,
        budget: Duration,
        mut each: impl FnMut(&mut S, &T),
        done: impl Fn(&S) -> bool,
    ) -> Result<bool, IpcError> {
        let deadline = crate::clock::now_ns() + budget.as_nanos() as u64;
        loop {
            self.drain(|m| each(state, m))?;
            if done(state) {
                return Ok(true);
            }
            if crate::clock::now_ns() > deadline {
                return Ok(false);
            }
            std::thread::yield_now();
        }
    }

    /// The oldest waiting sample, copied out; `None` when there is none. Never blocks.
    pub fn next(&self) -> Result<Option<T>, IpcError> {
        Ok(self.subscriber.receive().map_err(|e| err("receive", e))?.map(|s| *s.payload()))
    }

    /// Waits for a notification (at most `timeout`), then clears pending ones. A wait cut
    /// short by a signal (a stop and continue, or the supervisor's Ctrl-C handler) is resumed
    /// to the same deadline: a signal never ends a role.
    pub fn wait(&self, timeout: Option<Duration>) -> Result<(), IpcError> {
        let Some(timeout) = timeout else {
            loop {
                match self.listener.blocking_wait(|_| {}) {
                    Ok(_) => return Ok(()),
                    Err(ListenerWaitError::InterruptSignal) => continue,
                    Err(e) => return Err(err("wait", e)),
                }
            }
        };
        // Not the listener's own timed wait: it sleeps to a kernel-tick boundary (measured 4 to
        // 8 ms for a timeout of 0.2 to 3 ms at HZ = 250), which stalled the IO process's SYNC
        // between ticks. `ppoll` on its descriptor keeps the timeout to the microsecond.
        let deadline = std::time::Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            if left.is_zero() {
                return Ok(());
            }
            // SAFETY: the descriptor lives as long as the listener and is only polled here.
            let fd = unsafe { self.listener.file_descriptor().native_handle() };
            let mut p = libc::pollfd { fd, events: libc::POLLIN, revents: 0 };
            let ts = libc::timespec { tv_sec: left.as_secs() as libc::time_t, tv_nsec: left.subsec_nanos() as libc::c_long };
            // SAFETY: one valid pollfd, a valid timespec, no signal mask.
            let r = unsafe { libc::ppoll(&mut p, 1, &ts, std::ptr::null()) };
            if r < 0 {
                if std::io::Error::last_os_error().kind() == std::io::ErrorKind::Interrupted {
                    continue;
                }
                return Err(IpcError { what: "wait".into(), detail: std::io::Error::last_os_error().to_string() });
            }
            if r > 0 {
                if p.revents & (libc::POLLNVAL | libc::POLLERR) != 0 {
                    return Err(IpcError { what: "wait".into(), detail: format!("the event descriptor reports {:#x}", p.revents) });
                }
                // Woken: take the notifications (the caller reads the samples).
                return self.clear();
            }
        }
    }

    /// Waits like [`wait`](Self::wait), but first polls the subscriber for up to `spin`,
    /// yielding the CPU between polls. In lock-step the next sample usually arrives within
    /// one hop, and sleeping on the event costs a context switch and, on an idle core, a
    /// wake-up that is far slower. Notifications left by samples found while polling are
    /// cleared before sleeping, so the sleep is not cut short by an old one.
    pub fn wait_polling_first(&self, spin: Duration, timeout: Option<Duration>) -> Result<(), IpcError> {
        let until = std::time::Instant::now() + spin;
        loop {
            if self.subscriber.has_samples().map_err(|e| err("has_samples", e))? {
                return Ok(());
            }
            if std::time::Instant::now() >= until {
                break;
            }
            std::thread::yield_now();
        }
        self.clear()?;
        if self.subscriber.has_samples().map_err(|e| err("has_samples", e))? {
            return Ok(());
        }
        self.wait(timeout)
    }

    /// Clears pending notifications without blocking.
    pub fn clear(&self) -> Result<(), IpcError> {
        match self.listener.try_wait(|_| {}) {
            Ok(_) | Err(ListenerWaitError::InterruptSignal) => Ok(()),
            Err(e) => Err(err("try_wait", e)),
        }
    }
}
