//! From the record's flat columns to typed ROS 2 messages: column `agent0.ee.x` is field
//! `ee.x` of channel `/agent0`, and `agent0.command[2]` element 2 of its `float64[4] command`,
//! so Foxglove and PlotJuggler address every value by path (`/agent0.command[2]`). Every
//! value is a `float64`, laid out in CDR one after the other in the order of
//! [`ChannelLayout::columns`], so the encoder writes a row without looking at the schema.

use std::collections::BTreeMap;

/// One recorded value per tick: its name (`group.path`, `[k]` for an array element) and its
/// unit and meaning, which the schema carries as a comment.
#[derive(Debug, Clone, PartialEq)]
pub struct Column {
    pub name: String,
    pub unit: String,
}

impl Column {
    pub fn new(name: impl Into<String>, unit: impl Into<String>) -> Column {
        Column { name: name.into(), unit: unit.into() }
    }
}

/// A column set whose names cannot be laid out as messages (a bug in the caller's schema).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SchemaError {
    #[error("record has no `time` column")]
    NoTime,
    #[error("column `{0}`: a name part must be lower case letters, digits and `_`, starting with a letter")]
    BadName(String),
    #[error("column `{0}`: named twice, or both a value and a group")]
    Clash(String),
    #[error("column `{0}`: array elements must be numbered 0, 1, … with none missing")]
    Gap(String),
    #[error("two groups of columns would both be message type `{0}`: rename one")]
    TypeClash(String),
}

/// One channel: its topic, its ROS 2 message definition, and which row values its CDR body
/// holds, in order (`time` first).
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelLayout {
    pub topic: String,
    pub schema_name: String,
    pub schema: String,
    /// Row indices, in the order the message's `float64`s are laid out.
    pub columns: Vec<usize>,
}

/// A field of a message being built: a value, an array of values, or a nested message.
#[derive(Debug)]
enum Node {
    Value { col: usize, unit: String },
    Array { cols: BTreeMap<usize, usize>, unit: String },
    Message(Vec<(String, Node)>),
}

fn valid(part: &str) -> bool {
    let mut chars = part.chars();
    chars.next().is_some_and(|c| c.is_ascii_lowercase())
        && part.chars().all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
        && !part.ends_with('_')
        && !part.contains("__")
}

/// `"command[2]"` → `("command", Some(2))`.
fn split_index(part: &str) -> Option<(&str, Option<usize>)> {
    match part.strip_suffix(']').and_then(|p| p.split_once('[')) {
        Some((name, k)) => Some((name, Some(k.parse().ok()?))),
        None => Some((part, None)),
    }
}

fn insert(fields: &mut Vec<(String, Node)>, path: &[&str], col: usize, c: &Column) -> Result<(), SchemaError> {
    let clash = || SchemaError::Clash(c.name.clone());
    let (part, index) = split_index(path[0]).ok_or_else(|| SchemaError::BadName(c.name.clone()))?;
    if !valid(part) || (index.is_some() && path.len() > 1) {
        return Err(SchemaError::BadName(c.name.clone()));
    }
    let at = fields.iter().position(|(n, _)| n == part);
    match (path.len() > 1, index, at) {
        (true, _, None) => {
            let mut inner = Vec::new();
            insert(&mut inner, &path[1..], col, c)?;
            fields.push((part.to_string(), Node::Message(inner)));
        }
        (true, _, Some(i)) => match &mut fields[i].1 {
            Node::Message(inner) => insert(inner, &path[1..], col, c)?,
            _ => return Err(clash()),
        },
        (false, None, None) => fields.push((part.to_string(), Node::Value { col, unit: c.unit.clone() })),
        (false, Some(k), None) => fields.push((part.to_string(), Node::Array { cols: BTreeMap::from([(k, col)]), unit: c.unit.clone() })),
        (false, Some(k), Some(i)) => match &mut fields[i].1 {
            Node::Array { cols, .. } if !cols.contains_key(&k) => {
                cols.insert(k, col);
            }
            _ => return Err(clash()),
        },
        (false, None, Some(_)) => return Err(clash()),
    }
    Ok(())
}

/// `shoulder_ref` → `ShoulderRef`.
fn camel(path: &[&str]) -> String {
    path.iter().flat_map(|p| p.split('_')).map(|w| w[..1].to_ascii_uppercase() + &w[1..]).collect()
}

/// Writes one message definition (and queues its nested ones); appends its columns in order.
fn define(
    fields: &[(String, Node)],
    path: &[&str],
    text: &mut String,
    nested: &mut Vec<String>,
    columns: &mut Vec<usize>,
) -> Result<(), SchemaError> {
    use std::fmt::Write as _;
    for (name, node) in fields {
        match node {
            Node::Value { col, unit } => {
                columns.push(*col);
                let _ = writeln!(text, "float64 {name}{}", comment(unit));
            }
            Node::Array { cols, unit } => {
                if cols.keys().copied().ne(0..cols.len()) {
                    return Err(SchemaError::Gap(format!("{}.{name}", path.join("."))));
                }
                columns.extend(cols.values());
                let _ = writeln!(text, "float64[{}] {name}{}", cols.len(), comment(unit));
            }
            Node::Message(inner) => {
                let mut sub: Vec<&str> = path[1..].to_vec();
                sub.push(name);
                let ty = format!("cohort_msgs/{}", camel(&sub));
                let _ = writeln!(text, "{ty} {name}");
                let mut body = String::new();
                let mut full = path.to_vec();
                full.push(name);
                define(inner, &full, &mut body, nested, columns)?;
                // `a.foo_bar` and `a.foo.bar` would both be `FooBar`: one name, one definition.
                let section = format!("MSG: {ty}\n{body}");
                match nested.iter().find(|n| n.starts_with(&format!("MSG: {ty}\n"))) {
                    Some(n) if *n == section => {}
                    Some(_) => return Err(SchemaError::TypeClash(ty)),
                    None => nested.push(section),
                }
            }
        }
    }
    Ok(())
}

fn comment(unit: &str) -> String {
    if unit.is_empty() {
        String::new()
    } else {
        format!("  # {}", unit.replace('\n', " "))
    }
}

/// Column `time` goes into every channel; a name without a group goes to `plant`.
pub fn layout(columns: &[Column]) -> Result<Vec<ChannelLayout>, SchemaError> {
    let time = columns.iter().position(|c| c.name == "time").ok_or(SchemaError::NoTime)?;
    let mut groups: Vec<(String, Vec<(String, Node)>)> = Vec::new();
    for (i, c) in columns.iter().enumerate() {
        if i == time {
            continue;
        }
        let (group, rest) = c.name.split_once('.').unwrap_or(("plant", c.name.as_str()));
        if !valid(group) {
            return Err(SchemaError::BadName(c.name.clone()));
        }
        let at = match groups.iter().position(|(g, _)| g == group) {
            Some(at) => at,
            None => {
                let fields = vec![("time".to_string(), Node::Value { col: time, unit: columns[time].unit.clone() })];
                groups.push((group.to_string(), fields));
                groups.len() - 1
            }
        };
        let path: Vec<&str> = rest.split('.').collect();
        insert(&mut groups[at].1, &path, i, c)?;
    }
    let mut out = Vec::new();
    for (group, fields) in groups {
        let (mut text, mut nested, mut cols) = (String::new(), Vec::new(), Vec::new());
        text.push_str(&format!("# Cohort record, channel /{group}: one message per recorded tick\n"));
        define(&fields, &[&group], &mut text, &mut nested, &mut cols)?;
        for n in nested {
            text.push_str(&format!("{}\n{n}", "=".repeat(80)));
        }
        out.push(ChannelLayout {
            topic: format!("/{group}"),
            schema_name: format!("cohort_msgs/msg/{}", camel(&[&group])),
            schema: text,
            columns: cols,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cols(names: &[&str]) -> Vec<Column> {
        names.iter().map(|n| Column::new(*n, if n.ends_with('x') { "m" } else { "" })).collect()
    }

    #[test]
    fn names_become_nested_fields_and_arrays() {
        let l = layout(&cols(&[
            "time",
            "payload.x",
            "agent0.ee.x",
            "agent0.command[1]",
            "agent0.ee.y",
            "agent0.command[0]",
            "agent0.shoulder_ref.x",
        ]))
        .unwrap();
        assert_eq!(l.len(), 2);
        assert_eq!(
            (l[0].topic.as_str(), l[0].schema_name.as_str(), l[0].columns.clone()),
            ("/payload", "cohort_msgs/msg/Payload", vec![0, 1])
        );
        let a = &l[1];
        // time, ee.x, ee.y, command[0], command[1], shoulder_ref.x: CDR order follows the schema.
        assert_eq!(a.columns, vec![0, 2, 4, 5, 3, 6]);
        assert!(a.schema.contains("float64 time\n"), "{}", a.schema);
        assert!(a.schema.contains("cohort_msgs/Ee ee\n"));
        assert!(a.schema.contains("float64[2] command\n"));
        assert!(a.schema.contains("MSG: cohort_msgs/ShoulderRef\nfloat64 x  # m\n"), "{}", a.schema);
    }

    #[test]
    fn bad_names_are_refused() {
        assert_eq!(layout(&cols(&["payload.x"])), Err(SchemaError::NoTime));
        assert!(matches!(layout(&cols(&["time", "internal.0-1"])), Err(SchemaError::BadName(_))));
        assert!(matches!(layout(&cols(&["time", "a.x", "a.x"])), Err(SchemaError::Clash(_))));
        assert!(matches!(layout(&cols(&["time", "a.x", "a.x.y"])), Err(SchemaError::Clash(_))));
        assert!(matches!(layout(&cols(&["time", "a.c[0]", "a.c[2]"])), Err(SchemaError::Gap(_))));
        assert!(matches!(layout(&cols(&["time", "a.c[x]"])), Err(SchemaError::BadName(_))));
        assert!(matches!(layout(&cols(&["time", "a.foo_bar.x", "a.foo.bar.y"])), Err(SchemaError::TypeClash(_))));
        // The same shape under one name is defined once.
        let l = layout(&cols(&["time", "a.p.q.x", "a.r.q.x"])).unwrap();
        assert_eq!(l[0].schema.matches("MSG: cohort_msgs/PQ\n").count(), 1, "{}", l[0].schema);
    }
}
