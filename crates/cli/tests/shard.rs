//! `campaign --shard K/N` and `merge`: shards flown separately join into the CSV one run writes,
//! byte for byte, and the same summary (but for the wall-clock rates); shards that do not make
//! one whole campaign are refused with exit code 2 and nothing written.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("aeroscrew-shard-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn aeroscrew(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_aeroscrew"))
        .args(args)
        .output()
        .expect("the binary runs")
}

fn ok(out: &Output, what: &str) {
    assert!(
        out.status.success(),
        "{what}: {:?}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
}

fn campaign(dir: &Path, extra: &[&str]) {
    let mut args = vec!["campaign", "--flights", "5", "--seed", "4", "--out"];
    args.push(dir.to_str().unwrap());
    args.extend_from_slice(extra);
    ok(&aeroscrew(&args), &args.join(" "));
}

/// summary.json without the wall-clock rates.
fn summary(dir: &Path) -> Value {
    let mut v: Value =
        serde_json::from_slice(&std::fs::read(dir.join("summary.json")).unwrap()).unwrap();
    let m = v.as_object_mut().unwrap();
    for k in ["flights_per_second", "realtime_factor"] {
        assert!(m.remove(k).is_some(), "summary.json has `{k}`");
    }
    v
}

#[test]
fn merged_shards_are_the_single_run_byte_for_byte() {
    let root = tmp("parity");
    let whole = root.join("whole");
    campaign(&whole, &[]);
    let shards: Vec<PathBuf> = (0..3).map(|k| root.join(format!("s{k}"))).collect();
    // Shards in another order and with other thread counts than the single run.
    for k in [2, 0, 1] {
        let spec = format!("{k}/3");
        campaign(&shards[k], &["--shard", &spec, "--threads", "1"]);
    }
    let shard0 = std::fs::read_to_string(shards[0].join("flights.csv")).unwrap();
    let flights: Vec<&str> = shard0
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap())
        .collect();
    assert_eq!(flights, ["0", "3"], "shard 0/3 of 5 flights:\n{shard0}");

    let merged = root.join("merged");
    let mut args = vec!["merge"];
    let names: Vec<String> = shards.iter().map(|p| p.display().to_string()).collect();
    args.extend(names.iter().map(String::as_str));
    args.extend(["--out", merged.to_str().unwrap(), "--json"]);
    let out = aeroscrew(&args);
    ok(&out, "merge");
    let printed: Value = serde_json::from_slice(&out.stdout).expect("merge --json prints JSON");
    assert_eq!(printed["flights"], 5);

    let a = std::fs::read(whole.join("flights.csv")).unwrap();
    let b = std::fs::read(merged.join("flights.csv")).unwrap();
    assert!(a == b, "merged flights.csv differs from the single run's");
    assert_eq!(summary(&whole), summary(&merged));
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn incomplete_or_foreign_shards_are_refused() {
    let root = tmp("refused");
    let (a, b, c) = (root.join("a"), root.join("b"), root.join("c"));
    let run = |dir: &Path, seed: &str, k: &str| {
        let args = [
            "campaign",
            "--seed",
            seed,
            "--out",
            dir.to_str().unwrap(),
            "--flights",
            "2",
            "--shard",
            k,
        ];
        ok(&aeroscrew(&args), &args.join(" "));
    };
    run(&a, "1", "0/2");
    run(&b, "1", "1/2");
    run(&c, "2", "1/2");
    let out_dir = root.join("out");
    let o = out_dir.to_str().unwrap();
    let cases: [(&[&Path], &str); 3] = [
        (&[&a], "shards missing: 1/2"),
        (&[&a, &a], "given twice"),
        (&[&a, &c], "another campaign"),
    ];
    for (dirs, needle) in cases {
        let mut args = vec!["merge".to_string()];
        args.extend(dirs.iter().map(|d| d.display().to_string()));
        args.extend(["--out".into(), o.into()]);
        let out = Command::new(env!("CARGO_BIN_EXE_aeroscrew"))
            .args(&args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: `{needle}` not in {err}");
        assert!(
            !out_dir.join("flights.csv").exists(),
            "{args:?} wrote output"
        );
    }
    for bad in ["2/2", "1/0", "a/b"] {
        let out = aeroscrew(&["campaign", "--flights", "2", "--shard", bad]);
        assert_eq!(out.status.code(), Some(2), "--shard {bad}");
        assert!(String::from_utf8_lossy(&out.stderr).contains("shard"));
    }
    ok(
        &aeroscrew(&[
            "merge",
            a.to_str().unwrap(),
            b.to_str().unwrap(),
            "--out",
            o,
        ]),
        "merge a b",
    );
    let _ = std::fs::remove_dir_all(&root);
}
