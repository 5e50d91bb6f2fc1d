//! Starting and watching the child processes of a run: one binary, re-executed per role, its
//! stderr forwarded line by line (prefixed with the role) and kept for error reports.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};

/// A child process that could not be started.
#[derive(Debug, thiserror::Error)]
pub enum SpawnError {
    #[error("own executable: {0}")]
    OwnExecutable(std::io::Error),
    #[error("{role}: could not start: {}", why(.source))]
    Start { role: String, source: std::io::Error },
}

/// A failed fork in words that name the resource.
pub fn why(e: &std::io::Error) -> String {
    match e.raw_os_error() {
        Some(libc::EAGAIN) => format!("{e}: no more processes (a pids cgroup's pids.max or ulimit -u is reached)"),
        Some(libc::ENOMEM) => format!("{e}: no memory for another process"),
        _ => e.to_string(),
    }
}

impl From<SpawnError> for String {
    fn from(e: SpawnError) -> String {
        e.to_string()
    }
}

/// One child process and the tail of what it said on stderr.
pub struct ChildProc {
    pub role: String,
    pub child: Child,
    pub log: Arc<Mutex<Vec<String>>>,
    /// Set once the process is known to have exited.
    pub exited: Option<std::process::ExitStatus>,
}

impl ChildProc {
    pub fn spawn(role: &str, args: &[String]) -> Result<Self, SpawnError> {
        let exe = std::env::current_exe().map_err(SpawnError::OwnExecutable)?;
        let mut cmd = Command::new(exe);
        cmd.args(args).stdin(Stdio::null()).stdout(Stdio::null()).stderr(Stdio::piped());
        // Dies with this process (thread) from the fork on, not only once it has set itself
        // up: a supervisor killed during start-up leaves no orphan. If the supervisor is
        // already gone by then, the child goes at once.
        let parent = std::process::id() as libc::pid_t;
        // SAFETY: prctl, getppid and _exit are async-signal-safe and touch only the child.
        unsafe {
            use std::os::unix::process::CommandExt;
            cmd.pre_exec(move || {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                if libc::getppid() != parent {
                    libc::_exit(1);
                }
                Ok(())
            });
        }
        let mut child = cmd.spawn().map_err(|source| SpawnError::Start { role: role.to_string(), source })?;
        let log = Arc::new(Mutex::new(Vec::new()));
        if let Some(err) = child.stderr.take() {
            let (log, tag) = (log.clone(), role.to_string());
            let name = format!("stderr of {role}");
            let forwarder = std::thread::Builder::new().name(name).spawn(move || {
                for line in BufReader::new(err).lines().map_while(Result::ok) {
                    eprintln!("[{tag}] {line}");
                    if let Ok(mut l) = log.lock() {
                        l.push(line);
                        if l.len() > 20 {
                            l.remove(0);
                        }
                    }
                }
            });
            // Without its forwarder the child would block on a full pipe: stop it, say why.
            if let Err(source) = forwarder {
                let _ = child.kill();
                let _ = child.wait();
                return Err(SpawnError::Start { role: role.to_string(), source });
            }
        }
        Ok(ChildProc { role: role.to_string(), child, log, exited: None })
    }

    /// `true` while the process runs (reaps it once it has exited).
    pub fn alive(&mut self) -> bool {
        if self.exited.is_some() {
            return false;
        }
        match self.child.try_wait() {
            Ok(Some(status)) => {
                self.exited = Some(status);
                false
            }
            _ => true,
        }
    }

    pub fn signal(&self, sig: libc::c_int) {
        // SAFETY: kill with a pid we own (our child) and a valid signal number.
        unsafe {
            libc::kill(self.child.id() as libc::pid_t, sig);
        }
    }

    /// The last stderr lines, for a report.
    pub fn last_words(&self) -> String {
        self.log.lock().map(|l| l.join(" | ")).unwrap_or_default()
    }

    /// Waits up to `timeout` for a clean exit, then kills.
    pub fn finish(&mut self, timeout: std::time::Duration) {
        self.finish_while_progressing(timeout, &|| 0);
    }

    /// Waits for a clean exit as long as `progress` keeps changing (a writer finishing its
    /// files on a slow disk); kills only after `idle` without any. Whether it was killed is
    /// returned, for the report.
    pub fn finish_while_progressing(&mut self, idle: std::time::Duration, progress: &dyn Fn() -> u64) -> bool {
        let mut last = progress();
        let start = std::time::Instant::now();
        let mut since = start;
        // However much it writes, not for ever.
        while self.alive() && since.elapsed() < idle && start.elapsed() < crate::timeouts::CORE_FINISH_LIMIT {
            std::thread::sleep(crate::timeouts::FINISH_POLL);
            let now = progress();
            if now != last {
                (last, since) = (now, std::time::Instant::now());
            }
        }
        let killed = self.alive();
        if killed {
            self.signal(libc::SIGCONT);
            let _ = self.child.kill();
            self.exited = self.child.wait().ok();
        }
        killed
    }
}
