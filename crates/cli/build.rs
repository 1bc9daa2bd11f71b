//! Embeds the sources of the onboard and simulator crates (their `src/**/*.rs`) for `aeroscrew
//! config`, which prints every configuration field with the doc comment written where the field
//! is defined (`src/config_ref.rs`): the reference cannot drift from the code.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

fn collect(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        panic!("cannot read {}", dir.display());
    };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            collect(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

fn main() {
    let manifest = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("set by cargo"));
    let crates = manifest.parent().expect("crates/cli is in crates/");
    let mut files = Vec::new();
    for krate in ["onboard", "sim"] {
        let src = crates.join(krate).join("src");
        println!("cargo:rerun-if-changed={}", src.display());
        collect(&src, &mut files);
    }
    files.sort();
    let mut code = String::from(
        "/// `(path under crates/, text)` of every source file of the onboard and sim crates.\n\
         pub const SOURCES: &[(&str, &str)] = &[\n",
    );
    for f in &files {
        let rel = f.strip_prefix(crates).expect("under crates/");
        writeln!(
            code,
            "    ({:?}, include_str!({:?})),",
            rel.display().to_string(),
            f.display().to_string()
        )
        .expect("write to a String");
    }
    code.push_str("];\n");
    let out = PathBuf::from(std::env::var("OUT_DIR").expect("set by cargo")).join("sources.rs");
    std::fs::write(&out, code).expect("write OUT_DIR/sources.rs");
}
