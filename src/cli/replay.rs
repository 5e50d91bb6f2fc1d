//! `cohort replay RUN`: feeds each agent's recorded observations (its sensing and the
//! neighbour publications it saw) to a fresh copy of its controller and compares the
//! commands with those the run applied one tick later. A lock-step run replays bit for bit;
//! a real-time run shows where misses made the run differ from its controllers' intent.

use clap::Args;
use cohort_agents::interface::{agent_mask, Observation, Publication, PUBLICATION_LEN};
use cohort_plant::hosted::{Sensing, MAX_SENSING_LEN};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Args)]
pub struct ReplayArgs {
    /// The run's directory (record.mcap, and plan.json or scenario.toml), or runs/<id> for
    /// its latest run.
    pub run: PathBuf,
}

pub fn replay(args: &ReplayArgs) -> ExitCode {
    match run(args) {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::from(1),
        Err(e) => {
            eprintln!("cohort replay: {e}");
            ExitCode::from(2)
        }
    }
}

fn run(args: &ReplayArgs) -> Result<bool, String> {
    let run = super::run_dir::resolve(&args.run);
    let (record, unfinished) = cohort_record::read_mcap(&run.join("record.mcap"))?;
    if let Some(u) = unfinished {
        eprintln!("cohort replay: {u}");
    }
    let scenario = crate::roles::plan::scenario_of_run(&run)?;
    let mut setup = scenario.setup().map_err(|e| e.to_string())?;
    let kind = scenario.spec.plant.kind;
    let n = setup.agents.len();
    let rows = record.rows();
    let col = |name: String| record.column(&name).ok_or(format!("record has no column {name}"));
    let sensed_len = kind.sensing_len();
    let cmd_len = setup.plant.command_kind().len();
    let mut sensed = Vec::new();
    let mut published = Vec::new();
    let mut applied = Vec::new();
    let mut safe = Vec::new();
    let mut membership = Vec::new();
    for i in 0..n {
        sensed.push((0..sensed_len).map(|k| col(format!("agent{i}.sensed[{k}]"))).collect::<Result<Vec<_>, _>>()?);
        published.push((0..PUBLICATION_LEN).map(|k| col(format!("agent{i}.published[{k}]"))).collect::<Result<Vec<_>, _>>()?);
        applied.push((0..cmd_len).map(|k| col(format!("agent{i}.command[{k}]"))).collect::<Result<Vec<_>, _>>()?);
        safe.push(col(format!("agent{i}.safe"))?);
        membership.push(col(format!("agent{i}.out"))?);
    }
    let period = scenario.spec.period;
    let mut diverged = vec![0u64; n];
    let mut first = vec![None; n];
    let mut worst = vec![0.0f64; n];
    let mut compared = 0u64;
    let mut buf = [0.0; MAX_SENSING_LEN];
    let mut pub_buf = [0.0; PUBLICATION_LEN];
    let mut seen: Vec<Option<Publication>> = vec![None; n];
    for k in 0..rows.saturating_sub(1) {
        for j in 0..n {
            for (b, c) in pub_buf.iter_mut().zip(&published[j]) {
                *b = c[k];
            }
            seen[j] = Publication::from_values(&pub_buf);
        }
        // Who was out (and faulted) at tick k: the record keeps the tick's word.
        let mask = |f: &dyn Fn(f64) -> bool| agent_mask((0..n).filter(|&j| f(membership[j][k])));
        let (out, faulted) = (mask(&|v| v != 0.0), mask(&|v| v == 2.0));
        for i in 0..n {
            if safe[i][k] != 0.0 || safe[i][k + 1] != 0.0 {
                continue;
            }
            for (b, c) in buf.iter_mut().zip(&sensed[i]) {
                *b = c[k];
            }
            let own = Sensing::from_values(kind, &buf).ok_or("a sensed row shorter than its robot kind's")?;
            let out =
                setup.agents[i].tick(&Observation { tick: k as u64, time: k as f64 * period, own: &own, neighbours: &seen, out, faulted });
            let values = out.command.map_or([0.0; 4], |c| c.values);
            compared += 1;
            let diff = (0..cmd_len).map(|c| (values[c] - applied[i][c][k + 1]).abs()).fold(0.0, f64::max);
            let same = (0..cmd_len).all(|c| values[c].to_bits() == applied[i][c][k + 1].to_bits());
            if !same {
                diverged[i] += 1;
                first[i].get_or_insert(k);
                worst[i] = worst[i].max(diff);
            }
        }
    }
    println!("replayed {compared} agent-ticks of {} ({} ticks)", scenario.spec.id, rows);
    for i in 0..n {
        match first[i] {
            None => println!("agent {i}: every command reproduced bit for bit"),
            Some(k) => println!("agent {i}: {} commands differ, first at tick {k}, largest difference {:.3e}", diverged[i], worst[i]),
        }
    }
    Ok(diverged.iter().all(|&d| d == 0))
}
