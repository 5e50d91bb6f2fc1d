//! `cohort role …`: the child processes `cohort launch` starts (not for people to run).

use clap::{Args, Subcommand};
use cohort_runtime::realtime::RealtimeRequest;
use cohort_scenario::IoMode;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Args, Clone)]
pub struct Common {
    #[arg(long)]
    scenario: PathBuf,
    /// The run's iceoryx2 prefix.
    #[arg(long)]
    prefix: String,
    /// The run's output directory.
    #[arg(long)]
    out: PathBuf,
    #[arg(long)]
    period: Option<f64>,
    #[arg(long)]
    priority: Option<i32>,
    #[arg(long)]
    cpu: Option<usize>,
    /// Busy-poll instead of sleeping on events.
    #[arg(long)]
    spin: bool,
    /// The run's IO mode (off, hil, hardware).
    #[arg(long, default_value = "off")]
    io: String,
    /// The run is lock-step (waits between processes are bounded generously, not by a period).
    #[arg(long)]
    lockstep: bool,
    /// Ticks the run will release.
    #[arg(long)]
    ticks: Option<u64>,
    /// Lock-step: poll for the next message this long before sleeping, µs.
    #[arg(long, default_value_t = 0)]
    poll_us: u64,
}

fn io_mode(s: &str) -> IoMode {
    match s {
        "hil" => IoMode::Hil,
        "hardware" => IoMode::Hardware,
        _ => IoMode::Off,
    }
}

#[derive(Subcommand)]
pub enum RoleCommand {
    /// The plant: physics, sensing, the record.
    Plant(Common),
    /// The IO process: devices of the robots it serves.
    Io(Common),
    /// One agent's controller.
    Agent {
        #[arg(long)]
        index: usize,
        #[command(flatten)]
        common: Common,
    },
}

impl Common {
    fn role_args(self) -> crate::roles::RoleArgs {
        crate::roles::RoleArgs {
            scenario: self.scenario,
            prefix: self.prefix,
            out: self.out,
            period: self.period,
            realtime: RealtimeRequest { lock_memory: true, priority: self.priority, cpu: self.cpu },
            spin: self.spin,
            io: io_mode(&self.io),
            lockstep: self.lockstep,
            ticks: self.ticks,
            poll: std::time::Duration::from_micros(if self.lockstep { self.poll_us } else { 0 }),
        }
    }
}

pub fn run(cmd: RoleCommand) -> ExitCode {
    crate::roles::child_setup();
    let result = match cmd {
        RoleCommand::Plant(c) => crate::roles::plant::run(&c.role_args()),
        RoleCommand::Io(c) => crate::roles::io::run(&c.role_args()),
        RoleCommand::Agent { index, common: c } => crate::roles::agent::run(&c.role_args(), index),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{e}");
            ExitCode::from(3)
        }
    }
}
