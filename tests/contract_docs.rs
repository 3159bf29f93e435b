//! The repository carries its own contract (docs/contract.md): every "contract §N" citation in
//! code and docs names a section that exists there (and a quoted sub-section, where one is given),
//! and nothing points outside the clone for it.

use std::collections::BTreeSet;
use std::fs;
use std::path::{Path, PathBuf};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");
/// Folders with the project's own text; build outputs, runs and binary artefacts are skipped.
const SOURCES: &[&str] =
    &["src", "crates", "nodes", "msgs", "docs", "tests", "scripts", "launch_scripts", "dashboards"];
const EXTENSIONS: &[&str] = &["rs", "md", "py", "sh", "toml", "msg", "srv"];

fn text_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let p = e.path();
        let name = e.file_name().to_string_lossy().into_owned();
        if p.is_dir() {
            if name != "target" && !name.starts_with('.') {
                text_files(&p, out);
            }
        } else if p.extension().is_some_and(|x| EXTENSIONS.contains(&x.to_string_lossy().as_ref())) {
            out.push(p);
        }
    }
}

fn project_files() -> Vec<PathBuf> {
    let root = Path::new(ROOT);
    let mut files = vec![root.join("README.md"), root.join("BENCHMARKS.md")];
    for d in SOURCES {
        text_files(&root.join(d), &mut files);
    }
    files
}

/// `(section number, heading text)` of every `## §N` and `### Title` heading, the latter under
/// its section.
fn headings(contract: &str) -> (BTreeSet<u32>, Vec<(u32, String)>) {
    let (mut sections, mut subs, mut current) = (BTreeSet::new(), Vec::new(), 0);
    for line in contract.lines() {
        if let Some(rest) = line.strip_prefix("## §") {
            let n: u32 = rest
                .split_whitespace()
                .next()
                .and_then(|n| n.parse().ok())
                .unwrap_or_else(|| panic!("docs/contract.md: a section heading without a number: {line}"));
            sections.insert(n);
            current = n;
        } else if let Some(rest) = line.strip_prefix("### ") {
            subs.push((current, rest.to_string()));
        }
    }
    (sections, subs)
}

/// Every `contract §N` in `text`, with the quoted sub-section that follows it, if any.
fn citations(text: &str) -> Vec<(u32, Option<String>)> {
    let mut out = Vec::new();
    let mut rest = text;
    while let Some(i) = rest.find("contract §") {
        rest = &rest[i + "contract §".len()..];
        let digits: String = rest.chars().take_while(char::is_ascii_digit).collect();
        let Ok(n) = digits.parse() else { continue };
        let after = rest[digits.len()..].trim_start();
        let quoted = after.strip_prefix('"').and_then(|q| q.split('"').next()).map(str::to_string);
        out.push((n, quoted));
    }
    out
}

#[test]
fn every_contract_citation_names_a_section_of_docs_contract_md() {
    let contract = fs::read_to_string(Path::new(ROOT).join("docs/contract.md"))
        .expect("docs/contract.md: the repository's own copy of the contract");
    let (sections, subs) = headings(&contract);
    assert!(sections.len() >= 4, "docs/contract.md has sections §1-§4: {sections:?}");
    let mut cited = 0;
    let mut bad = Vec::new();
    for file in project_files() {
        let Ok(text) = fs::read_to_string(&file) else {
            continue;
        };
        for (n, quoted) in citations(&text) {
            cited += 1;
            if !sections.contains(&n) {
                bad.push(format!("{}: contract §{n} does not exist", file.display()));
            } else if let Some(q) = quoted
                && !subs.iter().any(|(s, h)| *s == n && h.starts_with(&q))
            {
                bad.push(format!("{}: contract §{n} has no sub-section \"{q}\"", file.display()));
            }
        }
    }
    assert!(bad.is_empty(), "broken contract citations:\n{}", bad.join("\n"));
    assert!(cited >= 20, "only {cited} citations found: is the scan reading the sources?");
}

#[test]
fn nothing_points_outside_the_clone_for_the_contract() {
    // Spelled in two halves so that this file does not match itself.
    let outside = ["../", "shared"].concat();
    let spec = ["SPEC", ".md"].concat();
    let mut bad = Vec::new();
    for file in project_files() {
        let Ok(text) = fs::read_to_string(&file) else {
            continue;
        };
        for (i, line) in text.lines().enumerate() {
            if line.contains(&outside) || line.contains(&spec) {
                bad.push(format!("{}:{}: {line}", file.display(), i + 1));
            }
        }
    }
    assert!(bad.is_empty(), "references outside the repository:\n{}", bad.join("\n"));
}

#[test]
fn the_citation_scanner_reads_numbers_and_quoted_sub_sections() {
    let c = citations(r#"see contract §1 "Park" and contract §3, not contract §x"#);
    assert_eq!(c, vec![(1, Some("Park".to_string())), (3, None)]);
}
