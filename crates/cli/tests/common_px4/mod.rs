//! A network namespace per test: `unshare -n`, loopback up with multicast on, and the
//! `aeroscrew` binary run there by a shell script; files in a temporary directory.

use std::path::{Path, PathBuf};
use std::process::Command;

/// Whether missing prerequisites fail (CI) rather than being reported as not run.
pub fn required() -> bool {
    std::env::var("AEROSCREW_REQUIRE_PEERS").is_ok_and(|v| v == "1")
}

/// Report a test that cannot run here: fails under `AEROSCREW_REQUIRE_PEERS=1`.
///
/// Written to the process's stderr directly rather than with `eprintln!`, which the test harness
/// captures and hides for a test that passes: the reader of `cargo test` sees every NOT RUN.
pub fn not_run(test: &str, why: &str) {
    use std::io::Write;
    let msg = format!("NOT RUN: {test}: {why}");
    if required() {
        panic!("{msg} (AEROSCREW_REQUIRE_PEERS=1: prerequisites are required)");
    }
    let _ = writeln!(std::io::stderr(), "{msg}");
}

/// A temporary directory for one test's namespace.
pub struct NetNs {
    dir: tempfile::TempDir,
}

/// What a script left.
pub struct Run {
    dir: PathBuf,
    pub status: std::process::ExitStatus,
    pub stderr: String,
}

impl NetNs {
    /// `None` (after saying why) when this machine cannot make a network namespace.
    pub fn new(test: &str) -> Option<Self> {
        let probe = Command::new("unshare")
            .args([
                "-n",
                "sh",
                "-c",
                "ip link set lo up && ip link set lo multicast on",
            ])
            .output();
        match probe {
            Ok(o) if o.status.success() => {}
            Ok(o) => {
                not_run(
                    test,
                    &format!(
                        "needs a network namespace (`unshare -n`, root) with loopback multicast: {}",
                        String::from_utf8_lossy(&o.stderr).trim()
                    ),
                );
                return None;
            }
            Err(e) => {
                not_run(test, &format!("needs `unshare` and `ip`: {e}"));
                return None;
            }
        }
        Some(Self {
            dir: tempfile::tempdir().expect("temporary directory"),
        })
    }

    /// The directory (`$DIR` in scripts).
    pub fn dir(&self) -> &Path {
        self.dir.path()
    }

    /// Run `script` with `sh` in a new network namespace; `$BIN` is the aeroscrew binary and
    /// `$DIR` the test's directory.
    pub fn run(&self, script: &str) -> Run {
        let full = format!(
            "set -u\nip link set lo up && ip link set lo multicast on || exit 97\n{script}"
        );
        let out = Command::new("unshare")
            .args(["-n", "sh", "-c", &full])
            .env("BIN", env!("CARGO_BIN_EXE_aeroscrew"))
            .env("DIR", self.dir())
            .env("ROS_DISTRO", "jazzy")
            .env("RUST_BACKTRACE", "1")
            .output()
            .expect("run unshare");
        Run {
            dir: self.dir().to_path_buf(),
            status: out.status,
            stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
        }
    }
}

impl Run {
    /// A file the script wrote ("" if none).
    pub fn file(&self, name: &str) -> String {
        std::fs::read_to_string(self.dir.join(name)).unwrap_or_default()
    }

    /// An exit code the script wrote to `name` (-1 if none).
    pub fn code(&self, name: &str) -> i32 {
        self.file(name).trim().parse().unwrap_or(-1)
    }

    /// Everything, for a failing assertion.
    pub fn dump(&self) -> String {
        let mut s = format!(
            "script status {:?}; stderr:\n{}\n",
            self.status, self.stderr
        );
        for f in [
            "px4.rc",
            "vehicle.rc",
            "px4.err",
            "vehicle.err",
            "vehicle.out",
            "peer.out",
            "peer.err",
        ] {
            let c = self.file(f);
            if !c.is_empty() {
                let tail: String = c
                    .chars()
                    .rev()
                    .take(4000)
                    .collect::<Vec<_>>()
                    .into_iter()
                    .rev()
                    .collect();
                s.push_str(&format!("--- {f}:\n{tail}\n"));
            }
        }
        s
    }
}
