//! `campaign --resume`: an interrupted campaign continues without flying finished flights again,
//! and ends with the same CSV as an uninterrupted one.

use std::path::PathBuf;
use std::process::Command;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("aeroscrew-resume-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn campaign(dir: &PathBuf, extra: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_aeroscrew"))
        .args(["campaign", "--flights", "6", "--seed", "11", "--out"])
        .arg(dir)
        .args(extra)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

#[test]
fn resumed_campaign_flies_only_the_missing_flights_and_matches() {
    let full = tmp("full");
    campaign(&full, &[]);
    let csv = std::fs::read_to_string(full.join("flights.csv")).unwrap();
    assert!(
        !full.join("flights.csv.partial").exists(),
        "the partial file is removed at the end"
    );

    // An interrupted run: three finished rows in the partial file, one torn line after them.
    let cut = tmp("cut");
    let rows: Vec<&str> = csv.lines().skip(1).collect();
    let mut partial = [rows[0], rows[2], rows[5]].join("\n");
    partial.push_str("\n3,1234,0.01");
    std::fs::write(cut.join("flights.csv.partial"), partial).unwrap();
    let out = campaign(&cut, &["--resume"]);
    assert!(out.contains("(3 resumed"), "{out}");
    assert_eq!(
        std::fs::read_to_string(cut.join("flights.csv")).unwrap(),
        csv
    );
    let _ = std::fs::remove_dir_all(&full);
    let _ = std::fs::remove_dir_all(&cut);
}
