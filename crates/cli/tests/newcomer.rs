//! What a new user meets first (issue 8): a bare `aeroscrew` flies seed 1, a closed pipe ends
//! `fly` without a panic, bad arguments are named plainly, a campaign's default directory
//! depends on its configuration and is printed, a too-large campaign is refused, and SIGINT
//! keeps what was flown for `--resume`.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_aeroscrew"))
}

fn run(args: &[&str]) -> Output {
    bin().args(args).output().expect("the binary runs")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("aeroscrew-newcomer-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Exit code 2, `needle` on stderr, no panic.
fn refused(out: &Output, needle: &str) {
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(err.contains(needle), "stderr lacks `{needle}`:\n{err}");
}

#[test]
fn bare_aeroscrew_flies_seed_1() {
    let out = run(&[]);
    let first = text(&out.stdout)
        .lines()
        .next()
        .unwrap_or_default()
        .to_string();
    assert!(first.starts_with("aeroscrew fly: seed 1,"), "{first}");
    assert_eq!(text(&out.stdout), text(&run(&["fly"]).stdout));
}

#[test]
fn fly_into_a_closed_pipe_does_not_panic() {
    let mut child = bin()
        .arg("fly")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The reader is gone before the first line is written, as `| head -1` is after one line.
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let err = text(&out.stderr);
    assert!(!err.contains("panicked"), "{err}");
    assert_ne!(out.status.code(), Some(101), "{err}");
}

#[test]
fn bad_arguments_are_named_plainly() {
    refused(&run(&["fly", "--seed", "-1"]), "`-1` is not a seed");
    refused(&run(&["campaign", "--seed", "x"]), "is not a seed");
    refused(&run(&["fly", "--hole", "abc"]), "`abc` is not a point");
    refused(
        &run(&["campaign", "--flights", "1000000000"]),
        "1 to 1000000",
    );
    let dir = tmp("logfile");
    let file = dir.join("a-file");
    std::fs::write(&file, "x").unwrap();
    let log = file.join("log.mcap");
    refused(
        &run(&["fly", "--hole", "0,0", "--log", log.to_str().unwrap()]),
        "is a file, not a directory",
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn fault_names_are_in_the_help() {
    let help = text(&run(&["fly", "--help"]).stdout);
    for name in ["mocap_gap_2s", "screw_jam", "rotor_80pct"] {
        assert!(help.contains(name), "{help}");
    }
}

fn out_dir(cwd: &Path, extra: &[&str]) -> PathBuf {
    let out = bin()
        .current_dir(cwd)
        .args(["campaign", "--flights", "1", "--json"])
        .args(extra)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", text(&out.stderr));
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    let dir = cwd.join(v["out_dir"].as_str().expect("out_dir"));
    assert!(dir.join("flights.csv").exists(), "{}", dir.display());
    dir
}

#[test]
fn default_campaign_directory_depends_on_the_configuration() {
    let cwd = tmp("dirs");
    let paper = out_dir(&cwd, &[]);
    let uncoupled = out_dir(&cwd, &["--no-coupling"]);
    let corner = out_dir(&cwd, &["--scenario", "corner"]);
    assert_ne!(paper, uncoupled);
    assert_ne!(paper, corner);
    assert_eq!(paper, out_dir(&cwd, &[]), "same flights, same directory");
    // The text summary says where both files are.
    let out = bin()
        .current_dir(&cwd)
        .args(["campaign", "--flights", "1"])
        .output()
        .unwrap();
    let s = text(&out.stdout);
    assert!(
        s.contains("flights.csv") && s.contains("summary.json"),
        "{s}"
    );
    let _ = std::fs::remove_dir_all(&cwd);
}

#[test]
fn sigint_keeps_the_flown_flights_for_resume() {
    let dir = tmp("sigint");
    let child = bin()
        .args([
            "campaign",
            "--flights",
            "100000",
            "--threads",
            "1",
            "--seed",
            "5",
        ])
        .arg("--out")
        .arg(&dir)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(1500));
    let pid = child.id().to_string();
    let kill = Command::new("kill").args(["-INT", &pid]).status().unwrap();
    assert!(kill.success());
    let out = child.wait_with_output().unwrap();
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{err}");
    assert!(err.contains("--resume"), "{err}");
    let partial = std::fs::read_to_string(dir.join("flights.csv.partial")).unwrap();
    let rows = partial.lines().count();
    assert!(
        err.contains(&format!("{rows} of 100000 flights")),
        "{rows} rows; {err}"
    );
    assert!(!dir.join("flights.csv").exists());

    // Resuming (here with fewer flights) ends with what an uninterrupted run writes.
    let resumed = bin()
        .args([
            "campaign",
            "--flights",
            "3",
            "--seed",
            "5",
            "--resume",
            "--out",
        ])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(resumed.status.success(), "{}", text(&resumed.stderr));
    let full = tmp("sigint-full");
    let whole = bin()
        .args(["campaign", "--flights", "3", "--seed", "5", "--out"])
        .arg(&full)
        .output()
        .unwrap();
    assert!(whole.status.success());
    assert_eq!(
        std::fs::read_to_string(dir.join("flights.csv")).unwrap(),
        std::fs::read_to_string(full.join("flights.csv")).unwrap()
    );
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_dir_all(&full);
}
