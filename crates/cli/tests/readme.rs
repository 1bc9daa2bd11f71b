//! The README and `docs/` kept honest against the code: the `aeroscrew fly` transcript in the
//! README is what the binary prints; the quick starts name commands and flags that exist (the
//! cheap ones are run); every relative link resolves; `docs/cli.md` names every command, flag,
//! JSON field and CSV column; and the development history (commit hashes, issue numbers, diary
//! phrases) stays in `docs/notebook/` and `CHANGELOG.md`.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn read(rel: &str) -> String {
    std::fs::read_to_string(root().join(rel)).unwrap_or_else(|e| panic!("{rel}: {e}"))
}

fn run(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_aeroscrew"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("the binary runs")
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// The fenced blocks of a Markdown text: (info string, lines), with the line number of the fence.
fn fences(text: &str) -> Vec<(usize, String, Vec<String>)> {
    let mut out = Vec::new();
    let mut open: Option<(usize, String, Vec<String>)> = None;
    for (i, line) in text.lines().enumerate() {
        let t = line.trim_start();
        if let Some(info) = t.strip_prefix("```") {
            match open.take() {
                Some(block) => out.push(block),
                None => open = Some((i, info.trim().to_string(), Vec::new())),
            }
        } else if let Some((_, _, lines)) = open.as_mut() {
            lines.push(line.to_string());
        }
    }
    out
}

/// The text outside fenced blocks and inline code spans, line by line (links and prose).
fn prose(text: &str) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    let mut in_fence = false;
    for (i, line) in text.lines().enumerate() {
        if line.trim_start().starts_with("```") {
            in_fence = !in_fence;
            continue;
        }
        if in_fence {
            continue;
        }
        // Drop inline code: `...` spans (an odd backtick count leaves the rest as it is).
        let mut kept = String::new();
        for (k, part) in line.split('`').enumerate() {
            if k % 2 == 0 {
                kept.push_str(part);
            } else {
                kept.push(' ');
            }
        }
        out.push((i + 1, kept));
    }
    out
}

/// Every Markdown page the tests read: the README, ARCHITECTURE, the changelog and `docs/**`.
fn pages() -> Vec<String> {
    let mut v = vec!["README.md".to_string(), "ARCHITECTURE.md".to_string()];
    if root().join("CHANGELOG.md").exists() {
        v.push("CHANGELOG.md".into());
    }
    fn walk(dir: &Path, rel: &str, out: &mut Vec<String>) {
        let mut entries: Vec<_> = std::fs::read_dir(dir)
            .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
            .flatten()
            .collect();
        entries.sort_by_key(|e| e.file_name());
        for e in entries {
            let name = e.file_name().to_string_lossy().into_owned();
            let path = e.path();
            if path.is_dir() {
                walk(&path, &format!("{rel}/{name}"), out);
            } else if name.ends_with(".md") {
                out.push(format!("{rel}/{name}"));
            }
        }
    }
    walk(&root().join("docs"), "docs", &mut v);
    v
}

/// GitHub's anchor of a heading: lower case, letters, digits, `-` and `_` kept, spaces to `-`.
fn slug(heading: &str) -> String {
    heading
        .trim()
        .to_lowercase()
        .chars()
        .filter_map(|c| match c {
            ' ' => Some('-'),
            c if c.is_alphanumeric() || c == '-' || c == '_' => Some(c),
            _ => None,
        })
        .collect()
}

fn anchors(text: &str) -> BTreeSet<String> {
    let mut in_fence = false;
    let mut out = BTreeSet::new();
    for line in text.lines() {
        if line.trim_start().starts_with("```") {
            in_fence = !in_fence;
            continue;
        }
        if !in_fence && line.starts_with('#') {
            out.insert(slug(line.trim_start_matches('#')));
        }
    }
    out
}

/// The targets of the Markdown links and images of a text, with their line numbers.
fn links(text: &str) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    for (n, line) in prose(text) {
        let mut rest = line.as_str();
        while let Some(k) = rest.find("](") {
            let after = &rest[k + 2..];
            let end = after.find(')').unwrap_or(after.len());
            out.push((n, after[..end].trim().to_string()));
            rest = &after[end.min(after.len())..];
        }
    }
    out
}

#[test]
fn the_readme_fly_transcript_is_what_fly_prints() {
    let readme = read("README.md");
    let marker = readme
        .lines()
        .position(|l| l.starts_with("<!-- fly transcript"))
        .expect("the README marks its fly transcript with `<!-- fly transcript ... -->`");
    let (_, _, shown) = fences(&readme)
        .into_iter()
        .find(|(line, _, _)| *line > marker)
        .expect("a fenced block after the marker");
    let out = run(&["fly"]);
    let printed: Vec<String> = stdout(&out).lines().map(str::to_string).collect();
    for (k, (a, b)) in shown.iter().zip(&printed).enumerate() {
        assert_eq!(
            a,
            b,
            "README transcript line {} differs from `aeroscrew fly` (re-run `cargo run --release -- fly` and paste its output)",
            k + 1
        );
    }
    assert_eq!(
        shown.len(),
        printed.len(),
        "the README transcript has {} lines, `aeroscrew fly` prints {}",
        shown.len(),
        printed.len()
    );
    // The exit code the README states: 0 exactly when the outcome is success.
    let success = printed
        .iter()
        .any(|l| l.starts_with("outcome") && l.ends_with(" success"));
    assert_eq!(out.status.code(), Some(if success { 0 } else { 1 }));
}

/// `aeroscrew SUB --help`, checked to succeed.
fn help(sub: &str, cache: &mut BTreeMap<String, String>) -> String {
    cache
        .entry(sub.to_string())
        .or_insert_with(|| {
            let args: Vec<&str> = if sub.is_empty() {
                vec!["--help"]
            } else {
                vec![sub, "--help"]
            };
            let o = run(&args);
            assert!(o.status.success(), "`aeroscrew {sub} --help` failed");
            stdout(&o)
        })
        .clone()
}

/// The subcommands `aeroscrew --help` lists.
fn subcommands(cache: &mut BTreeMap<String, String>) -> Vec<String> {
    let top = help("", cache);
    let mut out = Vec::new();
    let mut listing = false;
    for line in top.lines() {
        if line.starts_with("Commands:") {
            listing = true;
            continue;
        }
        if listing {
            if !line.starts_with("  ") {
                break;
            }
            if line.starts_with("   ") {
                continue; // a wrapped description
            }
            let name = line.split_whitespace().next().unwrap_or_default();
            if name != "help" {
                out.push(name.to_string());
            }
        }
    }
    assert!(out.contains(&"fly".to_string()), "{top}");
    out
}

/// Whether `text` holds the flag `--name` as a whole word.
fn has_flag(text: &str, flag: &str) -> bool {
    text.match_indices(flag).any(|(i, _)| {
        let next = text[i + flag.len()..].chars().next();
        let prev = text[..i].chars().next_back();
        !matches!(next, Some(c) if c.is_ascii_alphanumeric() || c == '-' || c == '_')
            && !matches!(prev, Some(c) if c.is_ascii_alphanumeric() || c == '-')
    })
}

/// The `--flags` of a help text or a command line.
fn flags(text: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    for (i, _) in text.match_indices("--") {
        if text[..i]
            .chars()
            .next_back()
            .is_some_and(|c| c.is_ascii_alphanumeric())
        {
            continue;
        }
        let name: String = text[i + 2..]
            .chars()
            .take_while(|c| c.is_ascii_alphanumeric() || *c == '-')
            .collect();
        if name.chars().next().is_some_and(|c| c.is_ascii_lowercase()) {
            out.insert(format!("--{name}"));
        }
    }
    out
}

#[test]
fn the_quick_starts_name_commands_that_exist() {
    let readme = read("README.md");
    let mut cache = BTreeMap::new();
    let subs = subcommands(&mut cache);
    let mut checked = 0;
    for (_, info, lines) in fences(&readme) {
        for line in lines {
            let cmd = line.split(" #").next().unwrap_or_default().trim();
            if info == "sh" {
                if let Some(rest) = cmd.strip_prefix("aeroscrew ") {
                    let sub = rest.split_whitespace().next().unwrap_or_default();
                    assert!(
                        subs.iter().any(|s| s == sub),
                        "README: `{cmd}`: no command `{sub}`"
                    );
                    let h = help(sub, &mut cache);
                    for f in flags(rest) {
                        assert!(
                            has_flag(&h, &f),
                            "README: `{cmd}`: `aeroscrew {sub}` has no `{f}`"
                        );
                    }
                    checked += 1;
                }
                if cmd.starts_with("cargo install --path crates/cli") {
                    let manifest = read("crates/cli/Cargo.toml");
                    assert!(
                        manifest.contains("name = \"aeroscrew\""),
                        "crates/cli does not build a binary called aeroscrew"
                    );
                }
                if let Some(rest) = cmd.strip_prefix("pip install ") {
                    let spec = rest.trim_matches('"');
                    if let Some((_, extras)) = spec.split_once('[') {
                        let py = read("crates/py/pyproject.toml");
                        for extra in extras.trim_end_matches(']').split(',') {
                            assert!(
                                py.lines()
                                    .any(|l| l.starts_with(&format!("{} = [", extra.trim()))),
                                "crates/py/pyproject.toml has no extra `{extra}`"
                            );
                        }
                    }
                }
            }
            if info == "python"
                && let Some(k) = cmd.find("gymnasium.make(\"")
            {
                let id: String = cmd[k + 16..].chars().take_while(|c| *c != '"').collect();
                let init = read("crates/py/python/aeroscrew/__init__.py");
                assert!(
                    init.contains(&format!("\"{id}\"")),
                    "README: the environment `{id}` is not what aeroscrew registers"
                );
            }
        }
    }
    assert!(
        checked >= 4,
        "the README's quick starts name fewer aeroscrew commands than expected"
    );
    // The cheap ones run: `aeroscrew fly` in the transcript test, the PX4 parameter file here.
    let params = run(&["px4", "--print-px4-params"]);
    assert!(params.status.success());
    assert!(stdout(&params).contains("CA_ROTOR_COUNT 6"));
}

#[test]
fn the_quick_starts_are_at_the_top_of_a_short_readme() {
    let readme = read("README.md");
    let lines: Vec<&str> = readme.lines().collect();
    assert!(
        lines.len() <= 210,
        "the README has {} lines (at most about 200)",
        lines.len()
    );
    let top = lines[..60.min(lines.len())].join("\n");
    for needle in [
        "cargo install --path crates/cli",
        "pip install \"./crates/py[gym]\"",
        "aeroscrew px4 ",
    ] {
        assert!(
            top.contains(needle),
            "`{needle}` is not in the README's first 60 lines"
        );
    }
}

#[test]
fn every_relative_link_resolves() {
    let mut bad = Vec::new();
    for page in pages() {
        let text = read(&page);
        let dir = Path::new(&page)
            .parent()
            .unwrap_or(Path::new(""))
            .to_path_buf();
        for (n, target) in links(&text) {
            if target.contains("://") || target.starts_with("mailto:") || target.is_empty() {
                continue;
            }
            let (path, anchor) = match target.split_once('#') {
                Some((p, a)) => (p.to_string(), Some(a.to_string())),
                None => (target.clone(), None),
            };
            let file = if path.is_empty() {
                root().join(&page)
            } else {
                root().join(&dir).join(&path)
            };
            if !file.exists() {
                bad.push(format!("{page}:{n}: `{target}`: no such file"));
                continue;
            }
            if let Some(a) = anchor
                && file.is_file()
            {
                let body = std::fs::read_to_string(&file).unwrap_or_default();
                if !anchors(&body).contains(&a) {
                    bad.push(format!(
                        "{page}:{n}: `{target}`: no heading with that anchor"
                    ));
                }
            }
        }
    }
    assert!(bad.is_empty(), "broken links:\n{}", bad.join("\n"));
}

#[test]
fn every_docs_page_is_linked_from_the_readme() {
    let readme = read("README.md");
    for entry in std::fs::read_dir(root().join("docs")).unwrap().flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        if name.ends_with(".md") {
            assert!(
                readme.contains(&format!("](docs/{name})")),
                "docs/{name} is not linked from the README"
            );
        }
    }
    assert!(readme.contains("](docs/notebook/README.md)"));
}

/// Whether `doc` names `key` in backticks.
fn names(doc: &str, key: &str) -> bool {
    doc.contains(&format!("`{key}`"))
}

#[test]
fn the_cli_reference_names_every_command_flag_field_and_column() {
    let doc = read("docs/cli.md");
    let mut cache = BTreeMap::new();
    let mut missing = Vec::new();
    for sub in subcommands(&mut cache) {
        if !doc.contains(&format!("\n## {sub}\n")) {
            missing.push(format!("a section `## {sub}`"));
        }
        for f in flags(&help(&sub, &mut cache)) {
            if f != "--help" && f != "--version" && !has_flag(&doc, &f) {
                missing.push(format!("`{sub} {f}`"));
            }
        }
    }
    // The fields of one flight's JSON, with those of its model error and its transitions.
    let fly: serde_json::Value =
        serde_json::from_str(&stdout(&run(&["fly", "--json", "--hole", "0,0"])))
            .expect("fly --json");
    let mut keys: Vec<String> = fly.as_object().unwrap().keys().cloned().collect();
    keys.extend(fly["model_error"].as_object().unwrap().keys().cloned());
    keys.extend(fly["transitions"][0].as_object().unwrap().keys().cloned());
    // The campaign's summary and its CSV columns.
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("c");
    let c = run(&[
        "campaign",
        "--flights",
        "2",
        "--threads",
        "1",
        "--json",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(c.status.success(), "{}", String::from_utf8_lossy(&c.stderr));
    let summary: serde_json::Value = serde_json::from_str(&stdout(&c)).expect("campaign --json");
    keys.extend(summary.as_object().unwrap().keys().cloned());
    for k in keys {
        if !names(&doc, &k) {
            missing.push(format!("JSON field `{k}`"));
        }
    }
    let csv = std::fs::read_to_string(out.join("flights.csv")).unwrap();
    for col in csv.lines().next().unwrap().split(',') {
        // Per-rotor columns are written once with `<i>` for the rotor's index.
        let generic: String = col
            .split('_')
            .map(|p| {
                if p.len() == 1 && p.as_bytes()[0].is_ascii_digit() {
                    "<i>"
                } else {
                    p
                }
            })
            .collect::<Vec<_>>()
            .join("_");
        if !names(&doc, col) && !names(&doc, &generic) {
            missing.push(format!("CSV column `{col}`"));
        }
    }
    assert!(
        missing.is_empty(),
        "docs/cli.md does not name:\n{}",
        missing.join("\n")
    );
}

/// Commits of other projects that the documentation must name: the PX4 source the SITL package
/// is built from, the px4_msgs the message definitions come from, and the snapshot of
/// gym-pybullet-drones (not on PyPI) the throughput benchmark installs.
const EXTERNAL_COMMITS: [&str; 3] = [
    "a64536802b",
    "86d8239e962f6939e05c3737784f60c02fa884db",
    "90b178a",
];

/// Phrases of a diary, not of documentation.
const DIARY: [&str; 8] = [
    "this session",
    "last session",
    "next session",
    "today",
    "yesterday",
    "for now",
    "not kept",
    "wip",
];

fn word_at(text: &str, i: usize, len: usize) -> bool {
    let prev = text[..i].chars().next_back();
    let next = text[i + len..].chars().next();
    !prev.is_some_and(char::is_alphanumeric) && !next.is_some_and(char::is_alphanumeric)
}

#[test]
fn the_development_history_stays_in_the_notebook() {
    let mut bad = Vec::new();
    for page in pages() {
        if page.starts_with("docs/notebook/") || page == "CHANGELOG.md" {
            continue;
        }
        for (n, line) in read(&page).lines().enumerate() {
            let lower = line.to_lowercase();
            for (i, _) in lower.match_indices("issue") {
                let rest = lower[i + 5..].trim_start_matches([' ', '#']);
                if word_at(&lower, i, 5) && rest.starts_with(|c: char| c.is_ascii_digit()) {
                    bad.push(format!("{page}:{}: an issue number: {line}", n + 1));
                }
            }
            for token in lower.split(|c: char| !c.is_ascii_alphanumeric()) {
                let hex = token.chars().all(|c| c.is_ascii_hexdigit());
                let digit = token.chars().any(|c| c.is_ascii_digit());
                let letter = token.chars().any(|c| c.is_ascii_alphabetic());
                if (7..=40).contains(&token.len())
                    && hex
                    && digit
                    && letter
                    && !EXTERNAL_COMMITS.contains(&token)
                {
                    bad.push(format!("{page}:{}: a commit hash `{token}`: {line}", n + 1));
                }
            }
            for phrase in DIARY {
                if lower
                    .match_indices(phrase)
                    .any(|(i, _)| word_at(&lower, i, phrase.len()))
                {
                    bad.push(format!("{page}:{}: `{phrase}`: {line}", n + 1));
                }
            }
        }
    }
    assert!(
        bad.is_empty(),
        "outside docs/notebook/ and CHANGELOG.md:\n{}",
        bad.join("\n")
    );
}
