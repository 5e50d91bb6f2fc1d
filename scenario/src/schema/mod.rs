//! Scenario files: parse, validate, build the plant and the agents. Every error names the
//! file, the line and the field, whether serde or a physical check found it.

mod io_bus;
mod io_spec;
mod locate;
mod runtime_spec;
mod spec;

pub use io_bus::{check_bus_names, check_shared_bus};
pub use io_spec::*;
pub use locate::locate;
pub use runtime_spec::*;
pub use spec::*;

use cohort_agents::controllers::BuildContext;
use cohort_agents::interface::Agent;
use cohort_plant::hosted::{PlantKind, PlantModel};
use cohort_plant::params::{check_positive, Num, ParamError};
use cohort_plant::sensors::Sensors;
use std::fmt;
use std::path::Path;

/// The most agents a scenario may have: the runtime's tick names each agent by one bit of
/// 64 (`cohort_runtime::tick::AgentSet::CAPACITY`; the binary checks the two agree).
pub const MAX_AGENTS: usize = 64;

/// The most static obstacles a scenario may list: what one avoidance law takes.
pub const MAX_OBSTACLES: usize = cohort_agents::unicycle::law::MAX_OBSTACLES;

/// A scenario that could not be loaded: where, which field, what is wrong.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioError {
    pub file: String,
    pub line: Option<usize>,
    pub field: Option<String>,
    pub message: String,
}

impl fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write_escaped(f, &self.file)?;
        if let Some(l) = self.line {
            write!(f, ":{l}")?;
        }
        if let Some(field) = &self.field {
            f.write_str(": field `")?;
            write_escaped(f, field)?;
            f.write_str("`")?;
        }
        f.write_str(": ")?;
        write_escaped(f, &self.message)
    }
}

/// Writes `s` with control characters escaped (`\n`, `\u{1b}`): an error is one line, and a
/// key or value quoted from a hostile file can neither break it nor drive the terminal.
fn write_escaped(f: &mut fmt::Formatter<'_>, s: &str) -> fmt::Result {
    for c in s.chars() {
        if c.is_control() {
            write!(f, "{}", c.escape_default())?;
        } else {
            write!(f, "{c}")?;
        }
    }
    Ok(())
}

impl std::error::Error for ScenarioError {}

/// A loaded, validated scenario: the spec and the file it came from.
#[derive(Debug, Clone)]
pub struct Scenario {
    pub spec: ScenarioSpec,
    pub file: String,
    text: String,
}

/// The plant and the agents of a scenario, ready to run.
pub struct Setup {
    pub plant: PlantModel,
    pub agents: Vec<Agent>,
    /// Each agent's sensors (noise streams), owned by the plant side.
    pub sensors: Vec<Sensors>,
}

impl Scenario {
    /// The largest scenario file read, bytes (the case studies are a few KiB).
    pub const MAX_FILE_BYTES: u64 = 1 << 20;

    /// Reads and validates a scenario file: a regular file of at most [`Self::MAX_FILE_BYTES`]
    /// (a FIFO would block the read for ever, a device or a huge file exhaust memory).
    pub fn load(path: &Path) -> Result<Self, ScenarioError> {
        let file = path.display().to_string();
        let text = crate::text_file::read_text(path, Self::MAX_FILE_BYTES).map_err(|e| {
            use crate::text_file::TextFileError as E;
            let message = match e {
                E::NotRegular => "not a regular file (a scenario is a TOML file)".into(),
                E::TooLarge { size, max } => format!("{size} bytes: a scenario file has at most {max}"),
                E::LongerThan { max } => format!("more than {max} bytes: a scenario file has at most that"),
                E::NotUtf8 => "stream did not contain valid UTF-8 (a scenario is a TOML file)".into(),
                E::Io(e) => e.to_string(),
            };
            ScenarioError { file: file.clone(), line: None, field: None, message }
        })?;
        Self::parse(&text, &file)
    }

    /// Parses and validates scenario text; `file` names it in errors.
    pub fn parse(text: &str, file: &str) -> Result<Self, ScenarioError> {
        let s = Self::from_validated(text, file)?;
        s.setup()?;
        Ok(s)
    }

    /// Parses scenario text without building it: for a scenario the supervisor has already
    /// validated (the run plan carries its text), so that each process builds only what it runs.
    pub fn from_validated(text: &str, file: &str) -> Result<Self, ScenarioError> {
        let spec: ScenarioSpec = toml::from_str(text).map_err(|e| {
            let message = e.message().trim().to_string();
            let line = e.span().map(|s| locate::line_of(text, s.start)).map(|l| locate::refine_line(text, l, &message));
            // serde names the type, not the key: the key is on the line it points at.
            let field = line
                .and_then(|l| text.lines().nth(l - 1))
                .and_then(|l| l.split_once('='))
                .map(|(k, _)| k.trim().to_string())
                .filter(|k| !k.is_empty() && !k.starts_with('['));
            ScenarioError { file: file.to_string(), line, field, message }
        })?;
        let mut spec = spec;
        // Drive keys left out take the robot kind's defaults (an arm has 2 drives, a WMM 4).
        let joints = if spec.plant.kind == PlantKind::Collective { 4 } else { 2 };
        for a in &mut spec.agents {
            if let Some(io) = &mut a.io {
                io.drives.fill_defaults(joints);
            }
        }
        Ok(Scenario { spec, file: file.to_string(), text: text.to_string() })
    }

    /// The file's text, as read.
    pub fn text(&self) -> &str {
        &self.text
    }

    /// The plant and its sensors alone (the plant process).
    pub fn build_plant(&self) -> Result<(PlantModel, Vec<Sensors>), ScenarioError> {
        self.plant().map_err(|e| self.error(e))
    }

    fn plant(&self) -> Result<(PlantModel, Vec<Sensors>), ParamError> {
        let s = &self.spec;
        let robots: Vec<_> = s.agents.iter().map(|a| a.robot.clone()).collect();
        let plant = s.plant.build(&robots, s.period, &|i| format!("agents[{i}].robot"))?;
        Ok((plant, (0..s.agents.len()).map(|i| Sensors::new(s.plant.noise, i)).collect()))
    }

    /// Agent `i`'s controller behind its guard, alone (agent process `i`).
    pub fn build_agent(&self, i: usize) -> Result<Agent, ScenarioError> {
        let n = self.spec.agents.len();
        if i >= n {
            return Err(ScenarioError {
                file: self.file.clone(),
                line: None,
                field: None,
                message: format!("no agent {i} in a scenario of {n}"),
            });
        }
        let payload = self.payload().map_err(|e| self.error(e))?;
        self.agent(i, payload.as_ref()).map_err(|e| self.error(e))
    }

    fn payload(&self) -> Result<Option<cohort_plant::collective::PayloadParams>, ParamError> {
        match (&self.spec.plant.payload, self.spec.plant.kind) {
            (Some(p), PlantKind::Collective) => Ok(Some(p.params(self.spec.agents.len())?)),
            _ => Ok(None),
        }
    }

    fn agent(&self, i: usize, payload: Option<&cohort_plant::collective::PayloadParams>) -> Result<Agent, ParamError> {
        let s = &self.spec;
        let a = &s.agents[i];
        let kind = s.plant.kind.command_kind();
        let at = format!("agents[{i}].controller");
        let limits = limits(a.limits.as_deref(), kind.len(), &format!("agents[{i}].limits"))?;
        let ctx = BuildContext { index: i, agents: s.agents.len(), period: s.period, payload, obstacles: &s.obstacles, at: &at, limits };
        let controller = a.controller.build(&ctx)?;
        if controller.kind() != kind {
            return Err(ParamError {
                field: format!("{at}.kind"),
                message: format!("produces {:?} commands but the plant takes {kind:?}", controller.kind()),
            });
        }
        Ok(Agent::new(controller, limits))
    }

    /// Turns a validation error into one that points into the file.
    pub fn error(&self, e: ParamError) -> ScenarioError {
        ScenarioError { file: self.file.clone(), line: locate(&self.text, &e.field), field: Some(e.field), message: e.message }
    }

    /// The longest run a scenario may ask for, s (about 116 days).
    pub const MAX_DURATION: f64 = 1e7;

    /// Builds a fresh plant and fresh agents (every run starts from the file's initial state).
    pub fn setup(&self) -> Result<Setup, ScenarioError> {
        self.build().map_err(|e| self.error(e))
    }

    fn build(&self) -> Result<Setup, ParamError> {
        let s = &self.spec;
        check_run_length(s.period, s.duration)?;
        check_names(s)?;
        s.runtime.validate()?;
        check_criteria(&s.criteria)?;
        if s.agents.len() > MAX_AGENTS {
            return Err(ParamError {
                field: "agents".into(),
                message: format!("{} agents; a run has at most {MAX_AGENTS} (one bit each in the tick message)", s.agents.len()),
            });
        }
        let (plant, sensors) = self.plant()?;
        let payload = self.payload()?;
        if s.obstacles.len() > MAX_OBSTACLES {
            return Err(ParamError {
                field: "obstacles".into(),
                message: format!(
                    "{} obstacles; a scenario has at most {MAX_OBSTACLES} (every agent checks each one every tick)",
                    s.obstacles.len()
                ),
            });
        }
        for (k, o) in s.obstacles.iter().enumerate() {
            cohort_plant::params::check_finite(&format!("obstacles[{k}].centre"), o.centre[0])?;
            cohort_plant::params::check_finite(&format!("obstacles[{k}].centre"), o.centre[1])?;
            check_positive(&format!("obstacles[{k}].avoidance"), o.avoidance)?;
            check_positive(&format!("obstacles[{k}].detection"), o.detection)?;
            if !(o.detection > o.avoidance) {
                return Err(ParamError {
                    field: format!("obstacles[{k}].detection"),
                    message: format!("must exceed the avoidance radius {}, got {}", o.avoidance, o.detection),
                });
            }
        }
        debug_assert_eq!(plant.command_kind(), s.plant.kind.command_kind());
        let agents = (0..s.agents.len()).map(|i| self.agent(i, payload.as_ref())).collect::<Result<Vec<_>, _>>()?;
        if s.faults.len() > MAX_AGENTS {
            return Err(ParamError {
                field: "faults".into(),
                message: format!("{} faults; a scenario injects at most {MAX_AGENTS}", s.faults.len()),
            });
        }
        for (k, f) in s.faults.iter().enumerate() {
            if f.agent >= s.agents.len() {
                return Err(ParamError {
                    field: format!("faults[{k}].agent"),
                    message: format!("no agent {} (there are {})", f.agent, s.agents.len()),
                });
            }
            check_positive(&format!("faults[{k}].at"), f.at)?;
        }
        for (i, a) in s.agents.iter().enumerate() {
            if let Some(io) = &a.io {
                // An arm: joint 1, joint 2; a WMM: wheel R, wheel L, joint 1, joint 2.
                let joints = match s.plant.kind {
                    PlantKind::Arm => 2,
                    PlantKind::Collective => 4,
                    PlantKind::Unicycles => return Err(ParamError {
                        field: format!("agents[{i}].io"),
                        message:
                            "devices can be mapped for a WMM (plant kind \"collective\") or the fixed-base arm (\"arm\"), not a unicycle"
                                .into(),
                    }),
                };
                io.validate(joints, s.io.mode == IoMode::Hardware).map_err(|e| e.under(&format!("agents[{i}].io")))?;
                if io.pose.is_some() && s.plant.kind != PlantKind::Collective {
                    return Err(ParamError {
                        field: format!("agents[{i}].io.pose"),
                        message: "a pose input is for a WMM's base; this robot has none".into(),
                    });
                }
            }
        }
        self.check_buses(s.io.mode)?;
        // A file whose own mode is off is checked as `--io hil` would run it, too.
        if s.io.mode == IoMode::Off {
            self.check_buses(IoMode::Hil)?;
        }
        Ok(Setup { plant, agents, sensors })
    }

    /// Robots sharing a bus under IO mode `mode` share its master: they must agree on it
    /// (checked when the file is loaded for its own mode, and for `--io` by the launcher).
    pub fn check_buses(&self, mode: IoMode) -> Result<(), ParamError> {
        let plan = self.io_plan(mode);
        let hardware = mode == IoMode::Hardware;
        let keyed: Vec<(usize, &AgentIoSpec, Option<String>)> =
            plan.iter().enumerate().filter_map(|(i, p)| p.as_ref().map(|io| (i, io, io.drives.bus_key(hardware)))).collect();
        if hardware {
            check_bus_names(&keyed).map_err(|(i, e)| e.under(&format!("agents[{i}].io")))?;
        }
        for bus in self.io_buses(mode) {
            let robots: Vec<(usize, &AgentIoSpec)> = bus.iter().filter_map(|&i| plan[i].as_ref().map(|io| (i, io))).collect();
            let name = bus.first().and_then(|&i| keyed.iter().find(|k| k.0 == i)).and_then(|k| k.2.clone()).unwrap_or_else(|| "bus".into());
            check_shared_bus(&robots, &name, hardware).map_err(|(i, e)| e.under(&format!("agents[{i}].io")))?;
        }
        Ok(())
    }

    /// The CAN buses of the robots with devices under IO mode `mode`: each a list of agent
    /// indices (in agent order) whose drives share one bus and its master.
    pub fn io_buses(&self, mode: IoMode) -> Vec<Vec<usize>> {
        let hardware = mode == IoMode::Hardware;
        let mut buses: Vec<(Option<String>, Vec<usize>)> = Vec::new();
        for (i, spec) in self.io_plan(mode).iter().enumerate() {
            let Some(spec) = spec else { continue };
            match spec.drives.bus_key(hardware) {
                Some(key) => match buses.iter_mut().find(|(k, _)| k.as_ref() == Some(&key)) {
                    Some((_, agents)) => agents.push(i),
                    None => buses.push((Some(key), vec![i])),
                },
                None => buses.push((None, vec![i])),
            }
        }
        buses.into_iter().map(|(_, agents)| agents).collect()
    }

    /// Each agent's devices under IO mode `mode`: its `[agents.io]` table, or, for an arm or a
    /// WMM without one, the defaults (so `--io hil` runs any arm or WMM scenario through the
    /// devices). All `None` when `mode` is off, and for unicycles.
    pub fn io_plan(&self, mode: IoMode) -> Vec<Option<AgentIoSpec>> {
        self.spec
            .agents
            .iter()
            .map(|a| match mode {
                IoMode::Off => None,
                _ => match self.spec.plant.kind {
                    PlantKind::Arm => Some(a.io.clone().unwrap_or_else(AgentIoSpec::arm_defaults)),
                    PlantKind::Collective => Some(a.io.clone().unwrap_or_else(AgentIoSpec::wmm_defaults)),
                    PlantKind::Unicycles => None,
                },
            })
            .collect()
    }

    /// Number of control periods in the run.
    pub fn ticks(&self) -> u64 {
        (self.spec.duration / self.spec.period).round() as u64
    }
}

fn limits(given: Option<&[f64]>, len: usize, field: &str) -> Result<[f64; 4], ParamError> {
    let mut out = [f64::INFINITY; 4];
    if let Some(l) = given {
        if l.len() != len {
            return Err(ParamError { field: field.into(), message: format!("needs {len} values, got {}", l.len()) });
        }
        for (k, &v) in l.iter().enumerate() {
            check_positive(&format!("{field}[{k}]"), v)?;
            out[k] = v;
        }
    }
    Ok(out)
}

/// Every number of `[criteria]` is a finite distance, force, time or count, >= 0 (windows
/// > 0): a NaN bound would pass or fail every run alike.
fn check_criteria(c: &CriteriaSpec) -> Result<(), ParamError> {
    use cohort_plant::params::check_non_negative as at_least_0;
    let bounds = [
        ("payload_error", c.payload_error),
        ("base_error", c.base_error),
        ("ee_error", c.ee_error),
        ("internal_force", c.internal_force),
        ("tracking_error", c.tracking_error),
        ("formation_error", c.formation_error),
    ];
    for (name, b) in bounds {
        if let Some(b) = b {
            at_least_0(&format!("criteria.{name}.max"), b.max)?;
            at_least_0(&format!("criteria.{name}.after"), b.after)?;
        }
    }
    let recovery = |at: &str, r: &Recovery| -> Result<(), ParamError> {
        at_least_0(&format!("{at}.max"), r.max)?;
        at_least_0(&format!("{at}.within"), r.within)
    };
    for (name, v) in [("obstacle_distance", c.obstacle_distance), ("robot_distance", c.robot_distance), ("control_lost", c.control_lost)] {
        if let Some(v) = v {
            at_least_0(&format!("criteria.{name}"), v)?;
        }
    }
    if let Some(r) = &c.recovery {
        recovery("criteria.recovery", r)?;
    }
    if let Some(k) = &c.contact {
        at_least_0("criteria.contact.force_error", k.force_error)?;
        check_positive("criteria.contact.window", k.window)?;
    }
    if let Some(f) = &c.fault {
        at_least_0("criteria.fault.payload_error_throughout", f.payload_error_throughout)?;
        recovery("criteria.fault.recovery", &f.recovery)?;
    }
    Ok(())
}

/// The id names the run's folder, and names tell robots apart: letters, digits, `-` and `_`
/// (names may have spaces too), at most 64, no two agents named alike.
fn check_names(s: &ScenarioSpec) -> Result<(), ParamError> {
    let ok = |v: &str, spaces: bool| {
        !v.is_empty() && v.len() <= 64 && v.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_' || (spaces && c == ' '))
    };
    if !ok(&s.id, false) {
        return Err(ParamError { field: "id".into(), message: format!("{:?}: an id is 1 to 64 letters, digits, - or _", s.id) });
    }
    let mut seen = std::collections::HashSet::new();
    for (i, a) in s.agents.iter().enumerate() {
        let Some(name) = &a.name else { continue };
        if !ok(name, true) {
            return Err(ParamError {
                field: format!("agents[{i}].name"),
                message: format!("{name:?}: a name is 1 to 64 letters, digits, spaces, - or _"),
            });
        }
        if !seen.insert(name.as_str()) {
            return Err(ParamError { field: format!("agents[{i}].name"), message: format!("{name:?} names two agents") });
        }
    }
    Ok(())
}

/// Control periods from 10 µs to 1 s, and runs of at most [`Scenario::MAX_DURATION`]: nothing
/// outside is a control run, and the bound keeps tick counts and records finite.
fn check_run_length(period: f64, duration: f64) -> Result<(), ParamError> {
    if !(1e-5..=1.0).contains(&period) {
        return Err(ParamError {
            field: "period".into(),
            message: format!("{} s: a control period lies between 1e-5 s (10 µs) and 1 s", Num(period)),
        });
    }
    if !(duration > 0.0 && duration <= Scenario::MAX_DURATION) {
        return Err(ParamError {
            field: "duration".into(),
            message: format!("{} s: a run lasts more than 0 s and at most {:e} s", Num(duration), Scenario::MAX_DURATION),
        });
    }
    if (duration / period).round() < 1.0 {
        return Err(ParamError {
            field: "duration".into(),
            message: format!("{} s is not one period of {} s: the run would have no tick", Num(duration), Num(period)),
        });
    }
    Ok(())
}

#[cfg(test)]
mod run_length_tests {
    use super::*;

    #[test]
    fn absurd_periods_and_durations_are_refused_naming_the_field() {
        let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/s05_two_wmm_bar.toml")).unwrap();
        for (key, value, field) in [
            ("period", "1e-9", "period"),
            ("period", "5.0", "period"),
            ("duration", "1e9", "duration"),
            ("duration", "1e-4", "duration"),
            ("substeps", "1000000000", "plant.substeps"),
        ] {
            let bad: String = text
                .lines()
                .map(|l| if l.starts_with(&format!("{key} =")) { format!("{key} = {value}") } else { l.to_string() })
                .collect::<Vec<_>>()
                .join("\n");
            let e = Scenario::parse(&bad, "s5.toml").unwrap_err();
            assert_eq!(e.field.as_deref(), Some(field), "{e}");
            assert!(e.line.is_some(), "{e}");
        }
    }
}

#[cfg(test)]
mod file_tests {
    use super::*;

    #[test]
    fn only_regular_files_of_bounded_size_are_read() {
        let dir = std::env::temp_dir().join(format!("cohort-scenario-files-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        // A FIFO: opening it to read would block until a writer came; it is refused at once.
        let fifo = dir.join("fifo.toml");
        let made = std::process::Command::new("mkfifo").arg(&fifo).status().expect("mkfifo");
        assert!(made.success());
        let e = Scenario::load(&fifo).unwrap_err();
        assert!(e.to_string().contains("fifo.toml") && e.message.contains("not a regular file"), "{e}");
        for special in ["/dev/zero", "/tmp"] {
            let e = Scenario::load(Path::new(special)).unwrap_err();
            assert!(e.message.contains("not a regular file"), "{special}: {e}");
        }
        let big = dir.join("big.toml");
        std::fs::write(&big, vec![b'#'; (Scenario::MAX_FILE_BYTES + 1) as usize]).unwrap();
        let e = Scenario::load(&big).unwrap_err();
        assert!(e.message.contains("at most"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

#[cfg(test)]
mod name_tests {
    use super::*;

    #[test]
    fn ids_and_agent_names_are_checked() {
        let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/s03_unicycles_head_on.toml")).unwrap();
        for (from, to, field) in [
            ("id = \"S3\"", "id = \"../../x\"", "id"),
            ("id = \"S3\"", "id = \"\"", "id"),
            ("name = \"east\"", "name = \"west\"", "agents[1].name"),
            ("name = \"east\"", "name = \"a/b\"", "agents[1].name"),
        ] {
            assert!(text.contains(from), "{from}");
            let e = Scenario::parse(&text.replace(from, to), "s3.toml").unwrap_err();
            assert_eq!(e.field.as_deref(), Some(field), "{to}: {e}");
        }
    }
}
