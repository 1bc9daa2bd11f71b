//! `aeroscrew config`: the reference is generated from the code's doc comments and cannot go
//! stale. It lists every field of the default configuration, the TOML it prints reads back to
//! the very configuration it describes, docs/configuration.md is its current output, and a wrong
//! file is refused naming the dotted field.

use aeroscrew_sim::SimConfig;
use std::collections::BTreeSet;
use std::path::PathBuf;
use std::process::{Command, Output};

fn run(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_aeroscrew"))
        .args(args)
        .output()
        .expect("the binary runs")
}

fn stdout(args: &[&str]) -> String {
    let out = run(args);
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).expect("UTF-8")
}

/// A file holding `text`, removed when the returned guard drops (a test that fails leaves
/// nothing behind in the temp directory either).
fn tmp(name: &str, text: &str) -> tempfile::TempPath {
    let file = tempfile::Builder::new()
        .prefix(&format!("aeroscrew-config-ref-{name}-"))
        .suffix(".toml")
        .tempfile()
        .unwrap();
    std::fs::write(file.path(), text).unwrap();
    file.into_temp_path()
}

/// Dotted paths of every value that is not a table.
fn leaves(prefix: &str, v: &toml::Value, out: &mut Vec<String>) {
    match v {
        toml::Value::Table(t) => {
            for (k, v) in t {
                let p = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                leaves(&p, v, out);
            }
        }
        _ => out.push(prefix.to_string()),
    }
}

/// The configuration `config --config FILE` prints is the one the file gives: for every
/// configuration the project ships.
#[test]
fn the_printed_toml_of_every_shipped_config_reads_back_to_it() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../configs");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let path = e.unwrap().path();
        if path.extension().is_none_or(|x| x != "toml") {
            continue;
        }
        let text = stdout(&["config", "--config", path.to_str().unwrap()]);
        let again = tmp(&format!("again-{n}"), &text);
        assert_eq!(
            SimConfig::from_file(&again).unwrap(),
            SimConfig::from_file(&path).unwrap(),
            "{}",
            path.display()
        );
        n += 1;
    }
    assert!(n >= 3, "{n} configs in {}", dir.display());
}

#[test]
fn the_printed_toml_reads_back_to_the_defaults() {
    let text = stdout(&["config", "--defaults"]);
    let path = tmp("defaults", &text);
    let cfg = SimConfig::from_file(&path).expect("the printed defaults are a valid config");
    assert_eq!(cfg, SimConfig::default());
    // Every field comes with its doc comment above it.
    let lines: Vec<&str> = text.lines().collect();
    for (i, line) in lines.iter().enumerate() {
        if line.contains(" = ") && !line.starts_with('#') {
            assert!(
                i > 0 && lines[i - 1].starts_with("# "),
                "`{line}` has no doc comment"
            );
        }
    }
}

#[test]
fn the_reference_lists_every_field_of_the_default_configuration() {
    let md = stdout(&["config", "--defaults", "--markdown"]);
    let mut listed = BTreeSet::new();
    let mut section = String::new();
    for line in md.lines() {
        if let Some(rest) = line.strip_prefix("## `[") {
            section = rest.trim_end_matches("]`").to_string();
        } else if let Some(rest) = line.strip_prefix("| `") {
            let name = rest.split('`').next().unwrap();
            let dotted = if section.is_empty() {
                name.to_string()
            } else {
                format!("{section}.{name}")
            };
            // Every row has a default (or says it is not set) and a description.
            let cells: Vec<&str> = line.split(" | ").collect();
            assert!(
                cells.len() >= 3 && !cells[2].trim().trim_end_matches('|').is_empty(),
                "{line}"
            );
            assert!(listed.insert(dotted), "listed twice: {line}");
        }
    }
    let mut fields = Vec::new();
    leaves(
        "",
        &toml::Value::try_from(SimConfig::default()).unwrap(),
        &mut fields,
    );
    assert!(fields.len() > 100, "{} fields", fields.len());
    let missing: Vec<&String> = fields.iter().filter(|f| !listed.contains(*f)).collect();
    assert!(
        missing.is_empty(),
        "fields not in the reference: {missing:?}"
    );
}

#[test]
fn docs_configuration_md_is_the_current_output() {
    let md = stdout(&["config", "--defaults", "--markdown"]);
    let page = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../docs/configuration.md");
    let on_disk = std::fs::read_to_string(&page).expect("docs/configuration.md exists");
    assert!(
        md == on_disk,
        "docs/configuration.md is not the output of the current code: regenerate it with \
         `cargo run -p aeroscrew -- config --defaults --markdown > docs/configuration.md`"
    );
}

#[test]
fn a_file_prints_its_configuration_and_a_wrong_one_is_refused() {
    let ok = tmp("ok", "[mission]\nsearch_time_limit_s = 60.0\n");
    let text = stdout(&["config", "--config", ok.to_str().unwrap()]);
    assert!(text.contains("\nsearch_time_limit_s = 60.0\n"), "{text}");
    assert!(text.contains("This file: the configuration of"), "{text}");
    let bad = tmp("bad", "[mission]\nsearch_time_limit_s = \"long\"\n");
    let out = run(&["config", "--config", bad.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("mission.search_time_limit_s"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    // One of --defaults and --config is needed.
    assert_eq!(run(&["config"]).status.code(), Some(2));
}
