//! `aeroscrew config`: the configuration with every table and field, its value and the doc
//! comment written where the field is defined in the code (which gives its unit and where the
//! default comes from), as a TOML file to start from or as the Markdown reference
//! (docs/configuration.md). Generated from the code, so it cannot go stale.
//!
//! How: the build script embeds the sources of the onboard and sim crates; the rustfmt-formatted
//! `pub struct` definitions are read for their doc comments and field types (a reader of this
//! workspace's own layout, not of all Rust: a field it cannot place fails loudly, and the tests
//! check that every field of the configuration is listed and that the TOML reads back to the
//! same configuration); the values come from serialising the configuration itself.

use crate::args::ConfigArgs;
use crate::scenario::EXIT_BAD_INPUT;
use aeroscrew_sim::SimConfig;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::process::ExitCode;

mod embedded {
    include!(concat!(env!("OUT_DIR"), "/sources.rs"));
}

/// A field of a struct as written in the source.
#[derive(Clone, Debug)]
struct Field {
    name: String,
    ty: String,
    doc: Vec<String>,
    skip: bool,
    /// Written in a form of its own (`#[serde(with = ...)]`): a value, whatever its type.
    custom: bool,
}

/// A `pub struct` with named fields, as written in the source.
#[derive(Clone, Debug)]
struct StructDef {
    name: String,
    file: &'static str,
    doc: Vec<String>,
    fields: Vec<Field>,
    /// Its fields are its serialised form (`#[derive(.., Deserialize)]`); otherwise it has a
    /// hand-written form of its own, documented by the field that holds it.
    derived: bool,
}

/// Whether a field's attributes keep it out of a configuration file (`#[serde(skip)]` or
/// `skip_deserializing`; `skip_serializing_if` only leaves a default out of the output).
fn skipped(attrs: &[String]) -> bool {
    attrs.iter().any(|a| {
        a.strip_prefix("#[serde(")
            .and_then(|x| x.strip_suffix(")]"))
            .is_some_and(|inner| {
                inner
                    .split(',')
                    .any(|t| matches!(t.trim(), "skip" | "skip_deserializing"))
            })
    })
}

/// One table of the configuration.
#[derive(Clone, Debug)]
pub struct Section {
    /// Dotted path (`search.coverage`); empty for the top level.
    pub path: String,
    /// The doc comment of the field that holds the table, then the struct's own.
    pub doc: Vec<String>,
    /// The struct and the file it is defined in.
    pub ty: String,
    /// File under crates/.
    pub file: &'static str,
    /// The table's fields that are not tables themselves.
    pub rows: Vec<Row>,
}

/// One field.
#[derive(Clone, Debug)]
pub struct Row {
    /// Field name.
    pub name: String,
    /// Its value as TOML (`None`: an optional field not set).
    pub value: Option<String>,
    /// Its doc comment.
    pub doc: Vec<String>,
}

fn doc_line(t: &str) -> Option<String> {
    let d = t.strip_prefix("///")?;
    if d.starts_with('/') {
        return None;
    }
    Some(d.strip_prefix(' ').unwrap_or(d).to_string())
}

/// Read an attribute that may span lines (`#[...]` with balanced brackets).
fn attribute<'a>(first: &str, lines: &mut impl Iterator<Item = &'a str>) -> String {
    let mut a = first.to_string();
    while a.matches('[').count() > a.matches(']').count() {
        match lines.next() {
            Some(l) => a.push_str(l.trim()),
            None => break,
        }
    }
    a
}

/// The named-field structs of one source file.
fn parse(file: &'static str, src: &'static str) -> Vec<StructDef> {
    let mut out = Vec::new();
    let mut doc: Vec<String> = Vec::new();
    let mut attrs: Vec<String> = Vec::new();
    let mut cur: Option<StructDef> = None;
    let mut lines = src.lines();
    while let Some(line) = lines.next() {
        let t = line.trim();
        if let Some(d) = doc_line(t) {
            doc.push(d);
            continue;
        }
        if t.starts_with("#[") {
            attrs.push(attribute(t, &mut lines));
            continue;
        }
        if let Some(s) = cur.as_mut() {
            if t == "}" {
                out.extend(cur.take());
            } else if !(t.is_empty() || t.starts_with("//")) {
                let mut f = t.to_string();
                while !f.ends_with(',') {
                    match lines.next() {
                        Some(l) => f.push_str(l.trim()),
                        None => break,
                    }
                }
                let body = f
                    .strip_prefix("pub(crate) ")
                    .or_else(|| f.strip_prefix("pub "))
                    .unwrap_or(&f);
                if let Some((name, ty)) = body.split_once(':') {
                    s.fields.push(Field {
                        name: name.trim().to_string(),
                        ty: ty.trim().trim_end_matches(',').trim().to_string(),
                        doc: std::mem::take(&mut doc),
                        skip: skipped(&attrs),
                        custom: attrs.iter().any(|a| a.contains("serde(with")),
                    });
                }
            } else if !t.is_empty() {
                // An ordinary comment between a field's doc and the field keeps the doc.
                continue;
            }
            doc.clear();
            attrs.clear();
            continue;
        }
        if let Some(rest) = t.strip_prefix("pub struct ")
            && rest.ends_with('{')
        {
            let name: String = rest
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            cur = Some(StructDef {
                name,
                file,
                doc: std::mem::take(&mut doc),
                fields: Vec::new(),
                derived: attrs
                    .iter()
                    .any(|a| a.starts_with("#[derive(") && a.contains("Deserialize")),
            });
        }
        doc.clear();
        attrs.clear();
    }
    out
}

/// The struct a field's type names: `Option<a::b::Name<T>>` -> `Name`, with the path it gave.
fn type_name(ty: &str) -> (&str, &str) {
    let mut t = ty.trim();
    while let Some(inner) = t.strip_prefix("Option<").and_then(|x| x.strip_suffix('>')) {
        t = inner.trim();
    }
    let t = t.split('<').next().unwrap_or(t);
    match t.rsplit_once("::") {
        Some((path, name)) => (name.trim(), path),
        None => (t, ""),
    }
}

/// Every named-field struct of the onboard and sim crates, by name.
fn structs() -> BTreeMap<String, Vec<StructDef>> {
    let mut map: BTreeMap<String, Vec<StructDef>> = BTreeMap::new();
    for (file, src) in embedded::SOURCES {
        for s in parse(file, src) {
            map.entry(s.name.clone()).or_default().push(s);
        }
    }
    map
}

fn resolve<'a>(
    map: &'a BTreeMap<String, Vec<StructDef>>,
    ty: &str,
) -> Result<Option<&'a StructDef>, String> {
    let (name, path) = type_name(ty);
    let Some(all) = map.get(name) else {
        return Ok(None);
    };
    if all.len() == 1 {
        return Ok(Some(&all[0]));
    }
    // Several structs of this name: the one whose file the type's path names.
    let module = path.rsplit("::").next().unwrap_or("");
    let hits: Vec<&StructDef> = all
        .iter()
        .filter(|s| !module.is_empty() && s.file.contains(module))
        .collect();
    match hits.as_slice() {
        [one] => Ok(Some(one)),
        _ => Err(format!(
            "`{ty}` names one of several structs {name} ({}); write its module path",
            all.iter().map(|s| s.file).collect::<Vec<_>>().join(", ")
        )),
    }
}

/// The tables of `value` (a serialised `ty`) at `path`, depth first.
fn walk(
    map: &BTreeMap<String, Vec<StructDef>>,
    path: &str,
    field_doc: &[String],
    ty: &str,
    value: &toml::Table,
    out: &mut Vec<Section>,
) -> Result<(), String> {
    let s = resolve(map, ty)?
        .ok_or_else(|| format!("`{path}`: no struct definition found for its type `{ty}`"))?;
    let mut doc = field_doc.to_vec();
    if !s.doc.is_empty() && s.doc != field_doc {
        if !doc.is_empty() {
            doc.push(String::new());
        }
        doc.extend(s.doc.iter().cloned());
    }
    let at = out.len();
    out.push(Section {
        path: path.to_string(),
        doc,
        ty: s.name.clone(),
        file: s.file,
        rows: Vec::new(),
    });
    let mut tables = Vec::new();
    for f in s.fields.iter().filter(|f| !f.skip) {
        let dotted = if path.is_empty() {
            f.name.clone()
        } else {
            format!("{path}.{}", f.name)
        };
        if f.doc.is_empty() {
            return Err(format!(
                "`{dotted}` has no doc comment ({} `{}`)",
                s.file, s.name
            ));
        }
        let table_type = if f.custom {
            None
        } else {
            resolve(map, &f.ty)?.filter(|s| s.derived)
        };
        match value.get(&f.name) {
            Some(toml::Value::Table(t)) if table_type.is_some() => {
                tables.push((dotted, f, t.clone()))
            }
            // A table left out of the output at its default is still a table of the file.
            None if table_type.is_some() => tables.push((dotted, f, toml::Table::new())),
            v => out[at].rows.push(Row {
                name: f.name.clone(),
                value: v.map(|v| v.to_string()),
                doc: f.doc.clone(),
            }),
        }
    }
    if let Some(k) = value
        .keys()
        .find(|k| !s.fields.iter().any(|f| !f.skip && &f.name == *k))
    {
        return Err(format!(
            "`{path}` has a field `{k}` that struct {} ({}) does not declare",
            s.name, s.file
        ));
    }
    for (dotted, f, t) in tables {
        walk(map, &dotted, &f.doc, &f.ty, &t, out)?;
    }
    Ok(())
}

/// The sections of a configuration, top level first.
pub fn sections(cfg: &SimConfig) -> Result<Vec<Section>, String> {
    let value = toml::Table::try_from(cfg).map_err(|e| format!("cannot serialise: {e}"))?;
    let mut out = Vec::new();
    walk(&structs(), "", &[], "SimConfig", &value, &mut out)?;
    Ok(out)
}

const TOML_HEAD: &str = "\
# aeroscrew configuration: every table and field with its value and the doc comment written
# where it is defined in the code (unit, and where the default comes from). Printed by
# `aeroscrew config`; a file for --config needs only the fields it changes.";

/// The configuration as a TOML file, every field preceded by its doc comment.
pub fn toml_text(sections: &[Section], what: &str) -> String {
    let mut s = format!("{TOML_HEAD}\n# This file: {what}.\n");
    for sec in sections {
        s.push('\n');
        if !sec.path.is_empty() {
            let _ = writeln!(s, "[{}]", sec.path);
        }
        for l in &sec.doc {
            let _ = writeln!(s, "#{}{l}", if l.is_empty() { "" } else { " " });
        }
        for r in &sec.rows {
            s.push('\n');
            for l in &r.doc {
                let _ = writeln!(s, "#{}{l}", if l.is_empty() { "" } else { " " });
            }
            match &r.value {
                Some(v) => {
                    let _ = writeln!(s, "{} = {v}", r.name);
                }
                None => {
                    let _ = writeln!(s, "# {} is not set (optional)", r.name);
                }
            }
        }
    }
    s
}

fn one_line(doc: &[String]) -> String {
    let mut t = String::new();
    for l in doc {
        if l.is_empty() {
            continue;
        }
        if !t.is_empty() {
            t.push(' ');
        }
        t.push_str(l.trim());
    }
    t.replace('|', "\\|")
}

const MD_HEAD: &str = "\
# Configuration reference

Every table and field of the configuration (the TOML file of `--config FILE` for `aeroscrew fly`,
`campaign`, `figures`, `px4` and `vehicle`; `config=` of the Python package), with its default and
the doc comment written where the field is defined in the code, which gives its unit and where
the default comes from (a table of the paper, or why the value was chosen). A file needs only the
fields it changes; `aeroscrew config --defaults` prints them all as a TOML file to start from,
`aeroscrew config --config FILE` the configuration a file gives.

This page is generated (`aeroscrew config --defaults --markdown > docs/configuration.md`); a test
compares it with the command's output, so change the code's doc comments, not this page.
";

/// The Markdown reference of the configuration.
pub fn markdown(sections: &[Section]) -> String {
    let mut s = String::from(MD_HEAD);
    for sec in sections {
        if sec.rows.is_empty() && sec.path.is_empty() {
            continue;
        }
        let title = if sec.path.is_empty() {
            "top level".to_string()
        } else {
            format!("`[{}]`", sec.path)
        };
        let _ = writeln!(s, "\n## {title}\n");
        let doc = one_line(&sec.doc);
        if !doc.is_empty() {
            let _ = writeln!(s, "{doc}\n");
        }
        let _ = writeln!(s, "`{}` in `crates/{}`.\n", sec.ty, sec.file);
        if sec.rows.is_empty() {
            continue;
        }
        s.push_str("| field | default | meaning, unit, source |\n| --- | --- | --- |\n");
        for r in &sec.rows {
            let v = match &r.value {
                Some(v) => format!("`{}`", v.replace('|', "\\|")),
                None => "not set".to_string(),
            };
            let _ = writeln!(s, "| `{}` | {v} | {} |", r.name, one_line(&r.doc));
        }
    }
    s
}

/// `aeroscrew config`.
pub fn run(a: &ConfigArgs) -> ExitCode {
    let (cfg, what) = match &a.config {
        Some(path) => match SimConfig::from_file(path) {
            Ok(c) => (c, format!("the configuration of {}", path.display())),
            Err(e) => {
                eprintln!("error: {e}");
                return ExitCode::from(EXIT_BAD_INPUT);
            }
        },
        None => (SimConfig::default(), "the defaults".to_string()),
    };
    let secs = match sections(&cfg) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: cannot document the configuration (a bug: please report it): {e}");
            return ExitCode::FAILURE;
        }
    };
    let text = if a.markdown {
        markdown(&secs)
    } else {
        toml_text(&secs, &what)
    };
    print!("{text}");
    ExitCode::SUCCESS
}
