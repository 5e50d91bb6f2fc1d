//! Finds the line of a configuration field such as `agents[1].controller.kp[2]` in a TOML
//! text, so an error about a value can point at it (serde only locates syntax and type errors).

use toml::de::{DeTable, DeValue};

enum Segment<'a> {
    Key(&'a str),
    Index(usize),
}

fn segments(path: &str) -> Vec<Segment<'_>> {
    let mut out = Vec::new();
    for part in path.split('.') {
        let (key, mut rest) = match part.find('[') {
            Some(i) => (&part[..i], &part[i..]),
            None => (part, ""),
        };
        if !key.is_empty() {
            out.push(Segment::Key(key));
        }
        while let Some(end) = rest.find(']') {
            if let Ok(i) = rest[1..end].parse() {
                out.push(Segment::Index(i));
            }
            rest = &rest[end + 1..];
        }
    }
    out
}

/// 1-based line of byte offset `at`.
pub fn line_of(text: &str, at: usize) -> usize {
    text[..at.min(text.len())].bytes().filter(|&b| b == b'\n').count() + 1
}

/// Tagged tables (`[agents.controller]`) are buffered by serde, so its errors point at the
/// table's header: look inside that table for the offending literal the message quotes, or
/// the unknown key it names, and point there instead.
pub fn refine_line(text: &str, line: usize, message: &str) -> usize {
    let lines: Vec<&str> = text.lines().collect();
    if !lines.get(line - 1).is_some_and(|l| l.trim_start().starts_with('[')) {
        return line;
    }
    let quoted = |open: char, close: char| message.split_once(open).and_then(|(_, r)| r.split_once(close)).map(|(x, _)| x.to_string());
    let needle = if message.starts_with("unknown field") {
        quoted('`', '`').map(|k| format!("{k} "))
    } else {
        quoted('"', '"').map(|v| format!("\"{v}\"")).or_else(|| quoted('`', '`'))
    };
    let Some(needle) = needle else { return line };
    for (i, l) in lines.iter().enumerate().skip(line) {
        if l.trim_start().starts_with('[') {
            break;
        }
        if l.contains(needle.as_str()) || (needle.ends_with(' ') && l.trim_start().starts_with(needle.trim_end()) && l.contains('=')) {
            return i + 1;
        }
    }
    line
}

/// The line of the deepest part of `path` present in `text`; `None` if not even the first is.
pub fn locate(text: &str, path: &str) -> Option<usize> {
    let root = DeTable::parse(text).ok()?;
    let mut best: Option<usize> = None;
    let mut table: Option<&DeTable<'_>> = Some(root.get_ref());
    let mut value: Option<&DeValue<'_>> = None;
    for seg in segments(path) {
        match seg {
            Segment::Key(k) => {
                let t = match (table, value) {
                    (Some(t), _) => t,
                    (None, Some(DeValue::Table(t))) => t,
                    _ => break,
                };
                let Some((key, v)) = t.iter().find(|(key, _)| key.get_ref().as_ref() == k) else { break };
                best = Some(key.span().start);
                table = None;
                value = Some(v.get_ref());
            }
            Segment::Index(i) => {
                let Some(DeValue::Array(a)) = value else { break };
                let Some(item) = a.get(i) else { break };
                best = Some(item.span().start);
                table = None;
                value = Some(item.get_ref());
            }
        }
    }
    best.map(|at| line_of(text, at))
}

#[cfg(test)]
mod tests {
    use super::*;

    const DOC: &str = "id = \"S5\"\n[plant]\nkind = \"collective\"\n\n[[agents]]\nname = \"a\"\n[agents.controller]\nkp = [1.0,\n  2.0, 3.0]\n\n[[agents]]\nname = \"b\"\n[agents.controller]\nkp = [4.0, 5.0, 6.0]\n";

    #[test]
    fn finds_nested_fields_and_array_items() {
        assert_eq!(locate(DOC, "plant.kind"), Some(3));
        assert_eq!(locate(DOC, "agents[0].controller.kp[1]"), Some(9));
        assert_eq!(locate(DOC, "agents[1].controller.kp[2]"), Some(14));
        assert_eq!(locate(DOC, "agents[1].name"), Some(12));
        // A missing leaf falls back to the deepest part that exists.
        assert_eq!(locate(DOC, "agents[1].controller.kv"), Some(13));
        assert_eq!(locate(DOC, "nothing.here"), None);
    }
}
