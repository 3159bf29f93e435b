//! The nodes' stdout protocol: one `<kind> <json>` line per event, each written in one `write`
//! (every node of a launch shares the launcher's stdout; a line written piecewise could be cut
//! by another node's). Readers — the launcher's benchmarks, scripts, tests — split a line with
//! [`parse`]. docs/ros2.md lists the lines.

use std::io::Write as _;

/// The world, once per episode: the episode's totals (`EpisodeReport`).
pub const SUMMARY: &str = "summary";
/// The world, for each action it did not get in time (the agent stays, no comm): a
/// [`Missing`].
pub const MISSING: &str = "missing";
/// Any node at exit with `GSG_REPORT_PUBLISHED=1`: messages published per topic.
pub const PUBLISHED: &str = "published";
/// The recorder at exit: the bag, its message count, messages per topic.
pub const RECORDED: &str = "recorded";
/// The Foxglove bridge once listening: its URL and channel count.
pub const FOXGLOVE: &str = "foxglove";

/// A `missing` line: which agent's action for which step, how long the world waited for it, and
/// whether this miss made it silent (later steps wait only the grace for it).
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Missing {
    pub agent: String,
    pub episode: u64,
    pub t: u64,
    pub waited_ms: u64,
    pub now_silent: bool,
}

/// Writes `<kind> <json>` as one line in one write to stdout.
pub fn emit(kind: &str, json: &str) {
    let mut line = String::with_capacity(kind.len() + json.len() + 2);
    line.push_str(kind);
    line.push(' ');
    line.push_str(json);
    line.push('\n');
    let mut out = std::io::stdout().lock();
    let _ = out.write_all(line.as_bytes());
    let _ = out.flush();
}

/// The JSON of a `kind` line, `None` for any other line.
pub fn parse<'a>(kind: &str, line: &'a str) -> Option<&'a str> {
    line.strip_prefix(kind)?.strip_prefix(' ')
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_line_is_its_kind_a_space_and_the_json() {
        assert_eq!(parse(SUMMARY, "summary {\"episode\":0}"), Some("{\"episode\":0}"));
        assert_eq!(parse(SUMMARY, "summaryx {}"), None);
        assert_eq!(parse(SUMMARY, "published {}"), None);
        assert_eq!(parse(RECORDED, "recorded"), None);
    }
}
