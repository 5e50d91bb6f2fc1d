//! `cohort role …`: the child processes `cohort launch` starts (not for people to run). Each
//! is told only where the run plan is (and, for an agent, which one it is).

use crate::roles::{Role, RoleArgs, RunPlan};
use clap::{Args, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Args, Clone)]
pub struct PlanArg {
    /// The run plan the supervisor wrote (`plan.json` in the run directory).
    #[arg(long)]
    plan: PathBuf,
}

#[derive(Subcommand)]
pub enum RoleCommand {
    /// The plant: physics, sensing, the record.
    Plant(PlanArg),
    /// The IO process: devices of the robots it serves.
    Io(PlanArg),
    /// One agent's controller.
    Agent {
        #[arg(long)]
        index: usize,
        #[command(flatten)]
        plan: PlanArg,
    },
    /// Removes the run's shared memory once its supervisor has ended, however it ended.
    Reaper {
        #[arg(long)]
        supervisor: u32,
        #[arg(long)]
        prefix: String,
    },
}

fn role_args(plan: &PlanArg, role: Role) -> Result<RoleArgs, String> {
    RoleArgs::from_plan(RunPlan::read(&plan.plan)?, role)
}

pub fn run(cmd: RoleCommand) -> ExitCode {
    if let RoleCommand::Reaper { supervisor, prefix } = &cmd {
        // Not `child_setup`: the reaper must outlive the supervisor, not die with it.
        return reap(*supervisor, prefix);
    }
    crate::roles::child_setup();
    let result = match cmd {
        RoleCommand::Plant(p) => role_args(&p, Role::Plant).and_then(|a| crate::roles::plant::run(&a)),
        RoleCommand::Io(p) => role_args(&p, Role::Io).and_then(|a| crate::roles::io::run(&a)),
        RoleCommand::Agent { index, plan } => role_args(&plan, Role::Agent(index)).and_then(|a| crate::roles::agent::run(&a, index)),
        RoleCommand::Reaper { .. } => unreachable!("handled above"),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{e}");
            ExitCode::from(3)
        }
    }
}

fn reap(supervisor: u32, prefix: &str) -> ExitCode {
    // Only the files of the run this supervisor started: `cohort_<its pid>_<nonce>_`.
    let nonce = prefix.strip_prefix(&format!("cohort_{supervisor}_")).and_then(|r| r.strip_suffix('_'));
    if !nonce.is_some_and(|n| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit())) {
        eprintln!("cohort role reaper: --prefix {prefix:?} is not the prefix of a run of pid {supervisor} (cohort_{supervisor}_<digits>_)");
        return ExitCode::from(2);
    }
    match cohort_runtime::supervise::reaper::reap(supervisor, prefix) {
        Ok(0) => ExitCode::SUCCESS,
        Ok(n) => {
            eprintln!(
                "cohort: the supervisor of run {prefix} (pid {supervisor}) ended without cleaning up: removed its {n} shared-memory files"
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("cohort role reaper: waiting for pid {supervisor}: {e}");
            ExitCode::from(3)
        }
    }
}
