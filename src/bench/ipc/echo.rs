//! The second process of `cohort bench ipc`: the same binary re-executed as the hidden
//! `cohort bench ipc-echo`. It opens the same services, tells the pinger its UDP ports on
//! stdout, then answers every ping of the schedule with a pong that carries the ping's stamps
//! and its own two (received, sent).

use super::side::{schedule, Role, Side};
use super::wire::Wire;
use super::MessageArg;
use clap::Args;
use cohort_msgs::{CommandMsg, SensorMsg, TickMsg};
use cohort_runtime::clock::now_ns;
use cohort_runtime::realtime::{apply, RealtimeRequest};
use std::io::Write;
use std::process::ExitCode;

#[derive(Args)]
pub struct EchoArgs {
    #[arg(long)]
    pub prefix: String,
    #[arg(long, value_enum)]
    pub message: MessageArg,
    #[arg(long)]
    pub blocks: u64,
    /// Round trips per variant per block, warm-up included.
    #[arg(long)]
    pub per_block: u64,
    /// The pinger's UDP ports, one per UDP variant.
    #[arg(long, value_delimiter = ',')]
    pub udp_ports: Vec<u16>,
    #[arg(long)]
    pub priority: Option<i32>,
    #[arg(long)]
    pub cpu: Option<usize>,
}

fn echo<T: Wire, const W: usize>(args: &EchoArgs) -> Result<(), String> {
    let mut side = Side::new::<T, W>(&args.prefix, Role::Echo)?;
    let ports: Vec<String> = side.udp_ports().iter().map(|p| p.to_string()).collect();
    side.connect_udp::<T>(&args.udp_ports)?;
    let report = apply(&RealtimeRequest { lock_memory: true, priority: args.priority, cpu: args.cpu });
    for r in report.refusals() {
        eprintln!("bench ipc echo: {r}; carrying on");
    }
    // The pinger starts once it reads this line: every port of ours exists by now.
    println!("ready {}", ports.join(","));
    std::io::stdout().flush().map_err(|e| format!("stdout: {e}"))?;
    for v in schedule(args.blocks) {
        let ep = side.endpoint(v)?;
        for _ in 0..args.per_block {
            let mut s = ep.recv()?;
            s.echo_received = now_ns();
            s.echo_sent = now_ns();
            ep.send(&s)?;
        }
    }
    Ok(())
}

pub fn run(args: &EchoArgs) -> ExitCode {
    // Dies with the pinger, so that no echo outlives a failed run.
    crate::roles::child_setup();
    let r = match args.message {
        MessageArg::Command => echo::<CommandMsg, { std::mem::size_of::<CommandMsg>() / 8 }>(args),
        MessageArg::Sensor => echo::<SensorMsg, { std::mem::size_of::<SensorMsg>() / 8 }>(args),
        MessageArg::Tick => echo::<TickMsg, { std::mem::size_of::<TickMsg>() / 8 }>(args),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("bench ipc echo: {e}");
            ExitCode::from(3)
        }
    }
}
