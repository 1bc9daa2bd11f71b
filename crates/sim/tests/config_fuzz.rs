//! Stable stand-in for the `fuzz/` target (which needs cargo-fuzz and a nightly-flagged build):
//! random TOML-ish text, and random mutations of a valid configuration, fed to
//! `SimConfig::from_toml`.
//!
//! Properties: it never panics; whatever it accepts validates, builds the onboard software and
//! survives a round trip through TOML; a NaN or an infinity in any number is refused; a value of
//! the wrong type or an unknown field is refused with an error that names the field.

use aeroscrew_onboard::Autopilot;
use aeroscrew_sim::SimConfig;
use proptest::prelude::*;
use proptest::sample::Index;
use proptest::test_runner::TestCaseError;
use toml::{Table, Value};

fn config(cases: u32) -> ProptestConfig {
    ProptestConfig {
        failure_persistence: None,
        ..ProptestConfig::with_cases(cases)
    }
}

/// The default configuration with every optional field present, as a TOML table.
fn base() -> Table {
    let mut cfg = SimConfig::default();
    cfg.faults.mocap_gaps = vec![[10.0, 0.5]];
    cfg.faults.imu_noise_scale = Some(1.0);
    cfg.faults.accel_bias_step = Some([20.0, 0.1, 0.0, 0.0]);
    cfg.faults.gust = Some([5.0, 1.0, 0.0, 3.0, 0.0]);
    cfg.faults.rotor_thrust_scale = Some([1.0, 1.0, 0.9, 1.0, 1.0, 1.0]);
    cfg.screw.jam_at = Some(0.5);
    SimConfig::from_toml(&toml::to_string(&cfg).unwrap(), "base.toml").expect("base is valid");
    toml::from_str(&toml::to_string(&cfg).unwrap()).unwrap()
}

/// A place in the table: the keys down to a value, and an index if it is an array element.
#[derive(Clone, Debug)]
struct Leaf {
    keys: Vec<String>,
    element: Option<usize>,
    value: Value,
}

fn leaves(t: &Table, prefix: &mut Vec<String>, out: &mut Vec<Leaf>) {
    for (k, v) in t {
        prefix.push(k.clone());
        match v {
            Value::Table(sub) => leaves(sub, prefix, out),
            Value::Array(a) => {
                out.push(Leaf {
                    keys: prefix.clone(),
                    element: None,
                    value: v.clone(),
                });
                for (i, x) in a.iter().enumerate() {
                    match x {
                        Value::Array(inner) => {
                            // [[start, duration], ...]: mutate inside the pair.
                            for y in inner {
                                out.push(Leaf {
                                    keys: prefix.clone(),
                                    element: Some(i),
                                    value: y.clone(),
                                });
                            }
                        }
                        _ => out.push(Leaf {
                            keys: prefix.clone(),
                            element: Some(i),
                            value: x.clone(),
                        }),
                    }
                }
            }
            _ => out.push(Leaf {
                keys: prefix.clone(),
                element: None,
                value: v.clone(),
            }),
        }
        prefix.pop();
    }
}

fn all_leaves(t: &Table) -> Vec<Leaf> {
    let mut out = Vec::new();
    leaves(t, &mut Vec::new(), &mut out);
    out
}

/// Replace the value at `leaf` (for an element of a pair list, the first number of the pair).
///
/// A leaf that an earlier stacked mutation has already replaced (a table or an array turned into
/// a scalar) is left alone: the place no longer exists, and the fuzz input stays what it was.
fn set(t: &mut Table, leaf: &Leaf, new: Value) {
    let (last, tables) = leaf.keys.split_last().unwrap();
    let mut cur = t;
    for k in tables {
        match cur.get_mut(k).and_then(Value::as_table_mut) {
            Some(next) => cur = next,
            None => return,
        }
    }
    let Some(slot) = cur.get_mut(last) else {
        return;
    };
    match leaf.element {
        None => *slot = new,
        Some(i) => match slot.as_array_mut().and_then(|a| a.get_mut(i)) {
            Some(Value::Array(inner)) if !inner.is_empty() => inner[0] = new,
            Some(x) => *x = new,
            None => {}
        },
    }
}

fn remove(t: &mut Table, leaf: &Leaf) {
    let (last, tables) = leaf.keys.split_last().unwrap();
    let mut cur = t;
    for k in tables {
        cur = cur.get_mut(k).unwrap().as_table_mut().unwrap();
    }
    cur.remove(last);
}

fn is_number(v: &Value) -> bool {
    matches!(v, Value::Float(_) | Value::Integer(_))
}

/// Feed `text`: it must not panic, and an accepted configuration must be sound. Returns the error
/// message if the text was refused.
fn feed(text: &str) -> Result<Option<String>, TestCaseError> {
    let r = std::panic::catch_unwind(|| SimConfig::from_toml(text, "fuzz.toml"));
    let r = match r {
        Ok(r) => r,
        Err(_) => return Err(TestCaseError::fail(format!("panicked on {text:?}"))),
    };
    match r {
        Ok(cfg) => {
            // An accepted configuration flies: 20 ms of a mission, without a panic and with a
            // finite end (from_toml has validated it already; re-validating could not fail).
            let mut short = cfg.clone();
            short.sim.time_limit_s = 0.02;
            let flown = std::panic::catch_unwind(|| {
                aeroscrew_sim::fly(&aeroscrew_sim::FlightSpec {
                    config: short,
                    seed: 1,
                    hole: None,
                    start: None,
                    record: false,
                })
            });
            prop_assert!(
                flown.as_ref().is_ok_and(|r| r.mission_time_s.is_finite()),
                "an accepted configuration panicked or did not end in flight: {text:?}"
            );
            prop_assert!(
                Autopilot::new(cfg.onboard_params()).is_ok(),
                "accepted a configuration the onboard software refuses"
            );
            let again = toml::to_string(&cfg).map_err(|e| TestCaseError::fail(e.to_string()))?;
            let back = SimConfig::from_toml(&again, "again.toml");
            prop_assert!(
                back.as_ref().is_ok_and(|b| *b == cfg),
                "accepted configuration does not round-trip: {back:?}"
            );
            Ok(None)
        }
        Err(e) => {
            let msg = e.to_string();
            prop_assert!(msg.contains("fuzz.toml"), "error without the file: {msg}");
            Ok(Some(msg))
        }
    }
}

#[derive(Clone, Debug)]
enum Mutation {
    /// A special number (NaN, inf, negative, huge, zero, tiny) in a numeric field.
    Number(Index, f64),
    /// A value of another type.
    WrongType(Index, Value),
    /// A field removed (falls back to its default).
    Remove(Index),
    /// An unknown field in an existing table.
    UnknownField(Index, String),
    /// An unknown table.
    UnknownTable(String),
}

fn special() -> impl Strategy<Value = f64> {
    prop_oneof![
        prop::sample::select(vec![
            f64::NAN,
            -f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            -1.0,
            -1e308,
            f64::MAX,
            f64::MIN,
            1e30,
            0.0,
            -0.0,
            1e-300,
            f64::MIN_POSITIVE,
            2.0,
            0.5,
        ]),
        -1e3..1e3f64,
    ]
}

fn wrong_value() -> impl Strategy<Value = Value> {
    prop_oneof![
        "[a-z]{0,6}".prop_map(Value::String),
        any::<bool>().prop_map(Value::Boolean),
        Just(Value::Array(Vec::new())),
        Just(Value::Array(vec![Value::String("x".into())])),
        Just(Value::Table(Table::new())),
        Just(Value::Datetime("1979-05-27T07:32:00Z".parse().unwrap())),
    ]
}

fn name() -> impl Strategy<Value = String> {
    "[a-z][a-z_]{0,10}x"
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        3 => (any::<Index>(), special()).prop_map(|(i, x)| Mutation::Number(i, x)),
        2 => (any::<Index>(), wrong_value()).prop_map(|(i, v)| Mutation::WrongType(i, v)),
        1 => any::<Index>().prop_map(Mutation::Remove),
        1 => (any::<Index>(), name()).prop_map(|(i, n)| Mutation::UnknownField(i, n)),
        1 => name().prop_map(Mutation::UnknownTable),
    ]
}

fn key_of(leaf: &Leaf) -> &str {
    leaf.keys.last().unwrap()
}

fn mutate_and_check(base: &Table, m: &Mutation) -> Result<(), TestCaseError> {
    let list = all_leaves(base);
    let mut t = base.clone();
    match m {
        Mutation::Number(i, x) => {
            let numeric: Vec<&Leaf> = list.iter().filter(|l| is_number(&l.value)).collect();
            let leaf = i.get(&numeric);
            set(&mut t, leaf, Value::Float(*x));
            let text = toml::to_string(&t).unwrap();
            let r = feed(&text)?;
            if !x.is_finite() {
                let msg = r.ok_or_else(|| {
                    TestCaseError::fail(format!("accepted {x} in {:?}", leaf.keys))
                })?;
                prop_assert!(
                    msg.contains(key_of(leaf)),
                    "{x} in {:?}: error does not name the field: {msg}",
                    leaf.keys
                );
            }
        }
        Mutation::WrongType(i, v) => {
            let leaf = i.get(&list);
            let same_kind = matches!(
                (&leaf.value, v),
                (Value::String(_), Value::String(_)) | (Value::Boolean(_), Value::Boolean(_))
            ) || (matches!(v, Value::Array(a) if a.is_empty())
                && leaf.value.is_array());
            set(&mut t, leaf, v.clone());
            let text = toml::to_string(&t).unwrap();
            let r = feed(&text)?;
            if !same_kind {
                let msg = r.ok_or_else(|| {
                    TestCaseError::fail(format!("accepted {v:?} in {:?}", leaf.keys))
                })?;
                prop_assert!(
                    msg.contains(key_of(leaf)),
                    "{v:?} in {:?}: error does not name the field: {msg}",
                    leaf.keys
                );
            }
        }
        Mutation::Remove(i) => {
            remove(&mut t, i.get(&list));
            feed(&toml::to_string(&t).unwrap())?;
        }
        Mutation::UnknownField(i, n) => {
            let leaf = i.get(&list);
            let (_, tables) = leaf.keys.split_last().unwrap();
            let mut cur = &mut t;
            for k in tables {
                cur = cur.get_mut(k).unwrap().as_table_mut().unwrap();
            }
            cur.insert(n.clone(), Value::Float(1.0));
            let msg = feed(&toml::to_string(&t).unwrap())?
                .ok_or_else(|| TestCaseError::fail(format!("accepted unknown field {n}")))?;
            prop_assert!(msg.contains(n.as_str()), "{msg}");
        }
        Mutation::UnknownTable(n) => {
            let mut sub = Table::new();
            sub.insert("a".into(), Value::Integer(1));
            t.insert(n.clone(), Value::Table(sub));
            let msg = feed(&toml::to_string(&t).unwrap())?
                .ok_or_else(|| TestCaseError::fail(format!("accepted unknown table {n}")))?;
            prop_assert!(msg.contains(n.as_str()), "{msg}");
        }
    }
    Ok(())
}

/// Pieces of TOML: headers, keys, values and punctuation, in any order.
fn token() -> impl Strategy<Value = String> {
    let fixed: Vec<&'static str> = vec![
        "[vehicle]",
        "[vehicle.rotors]",
        "[contact]",
        "[search]",
        "[mission]",
        "[faults]",
        "[sim]",
        "[[faults]]",
        "[",
        "]",
        "{",
        "}",
        "=",
        " = ",
        ",",
        ".",
        "\n",
        "\"",
        "'",
        "\"\"\"",
        "#",
        "mass",
        "threshold",
        "diameter",
        "rays",
        "pattern",
        "mocap_gaps",
        "gust",
        "speed_max",
        "rate_hz",
        "nan",
        "-inf",
        "+inf",
        "1e308",
        "-1e400",
        "0x10",
        "1_0",
        "-0",
        "true",
        "1979-05-27",
        "\"spiral\"",
        "\u{feff}",
        "é",
    ];
    prop_oneof![
        4 => prop::sample::select(fixed).prop_map(str::to_string),
        1 => any::<f64>().prop_map(|x| x.to_string()),
        1 => any::<i64>().prop_map(|x| x.to_string()),
        1 => "\\PC{0,4}",
    ]
}

proptest! {
    #![proptest_config(config(400))]

    #[test]
    fn one_mutation_of_a_valid_config(m in mutation()) {
        mutate_and_check(&base(), &m)?;
    }

    #[test]
    fn toml_ish_text_never_panics(tokens in prop::collection::vec(token(), 0..40)) {
        feed(&tokens.concat())?;
    }

    #[test]
    fn arbitrary_text_never_panics(text in "\\PC{0,200}") {
        feed(&text)?;
    }

    #[test]
    fn cut_and_spliced_valid_config_never_panics(
        cut in any::<Index>(),
        len in 0usize..200,
        insert in prop::collection::vec(token(), 0..4),
    ) {
        let text = toml::to_string(&base()).unwrap();
        let mut at = cut.index(text.len() + 1);
        while !text.is_char_boundary(at) {
            at -= 1;
        }
        let mut end = (at + len).min(text.len());
        while !text.is_char_boundary(end) {
            end -= 1;
        }
        let spliced = format!("{}{}{}", &text[..at], insert.concat(), &text[end..]);
        feed(&spliced)?;
    }
}

proptest! {
    #![proptest_config(config(64))]

    #[test]
    fn several_mutations_never_panic(ms in prop::collection::vec(mutation(), 1..6)) {
        // Stacked mutations: only the no-panic and accepted-is-sound properties hold.
        let list = all_leaves(&base());
        let mut t = base();
        for m in &ms {
            match m {
                Mutation::Number(i, x) => {
                    let numeric: Vec<&Leaf> = list.iter().filter(|l| is_number(&l.value)).collect();
                    let leaf = i.get(&numeric);
                    set(&mut t, leaf, Value::Float(*x));
                }
                Mutation::WrongType(i, v) => set(&mut t, i.get(&list), v.clone()),
                Mutation::UnknownTable(n) => {
                    t.insert(n.clone(), Value::Table(Table::new()));
                }
                Mutation::Remove(_) | Mutation::UnknownField(..) => {}
            }
        }
        feed(&toml::to_string(&t).unwrap())?;
    }
}

#[test]
fn every_numeric_field_refuses_nan_and_infinity_by_name() {
    // Exhaustive over the fields, so no field is left to chance.
    let base = base();
    let list = all_leaves(&base);
    assert!(list.iter().filter(|l| is_number(&l.value)).count() > 150);
    let mut failures = Vec::new();
    for leaf in list.iter().filter(|l| is_number(&l.value)) {
        for x in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let mut t = base.clone();
            set(&mut t, leaf, Value::Float(x));
            match SimConfig::from_toml(&toml::to_string(&t).unwrap(), "fuzz.toml") {
                Ok(_) => failures.push(format!(
                    "{:?}[{:?}] = {x} accepted",
                    leaf.keys, leaf.element
                )),
                Err(e) if !e.to_string().contains(key_of(leaf)) => {
                    failures.push(format!("{:?} = {x}: {e}", leaf.keys))
                }
                Err(_) => {}
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
