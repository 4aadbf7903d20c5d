//! The scene parser under random input: every built-in scene's TOML with lines deleted,
//! duplicated or given random values (zero, negatives, 1e308, NaN, huge integers, wrong
//! types, formulas from a small grammar of valid and invalid pieces), and random `--set`
//! overrides over the real key names, through the path `cosim run` and `cosim validate` take
//! ([`cosim::parse_scene`]: the format's checks and the built-in fluid's). Properties: no
//! panic; every rejection names a key or a line of the file; an accepted scene written out as
//! TOML (what a run logs and gives its nodes) loads again to the same scene.

use cosim::scenes::BUILT_IN;
use proptest::prelude::*;
use proptest::sample::{select, Index};
use std::collections::BTreeSet;
use std::sync::OnceLock;

/// Cases in the default test run.
const CASES: u32 = 10_000;

/// Every dotted key path the built-in scenes hold, with every default spelled out (their
/// resolved TOML): what `--set` reaches, and what a rejection may name.
fn key_paths() -> &'static Vec<String> {
    static KEYS: OnceLock<Vec<String>> = OnceLock::new();
    KEYS.get_or_init(|| {
        let mut keys = BTreeSet::new();
        for (name, text) in BUILT_IN {
            let scene = cosim::parse_scene(name, text, &[] as &[&str]).expect("a built-in scene loads");
            let table: toml::Table = scene.to_toml().parse().expect("the resolved scene is TOML");
            collect_keys(&table, "", &mut keys);
        }
        keys.into_iter().collect()
    })
}

fn collect_keys(table: &toml::Table, prefix: &str, out: &mut BTreeSet<String>) {
    for (k, v) in table {
        let path = format!("{prefix}{k}");
        match v {
            toml::Value::Table(t) => collect_keys(t, &format!("{path}."), out),
            toml::Value::Array(items) if items.iter().any(|i| i.is_table()) => {
                for (i, item) in items.iter().enumerate() {
                    if let Some(t) = item.as_table() {
                        collect_keys(t, &format!("{path}[{i}]."), out);
                    }
                }
            }
            _ => {
                out.insert(path);
            }
        }
    }
}

/// A formula from a small grammar: numbers in every spelling, the variables (and one that
/// is not), functions, operators, and pieces that do not parse.
fn formula() -> impl Strategy<Value = String> {
    let atom = select(vec![
        "x", "t", "L", "pi", "1", "0", "-1", "2.5", ".5", "5.", "1e6", "2.5E-3", "1e308", "1e-308", "y", "2x", "1e",
    ])
    .prop_map(str::to_string);
    atom.prop_recursive(3, 12, 2, |inner| {
        prop_oneof![
            (select(vec!["sin", "cos", "exp", "ln", "sqrt", "abs", "tanh", "max", "nosuch"]), inner.clone())
                .prop_map(|(f, a)| format!("{f}({a})")),
            (inner.clone(), select(vec!["+", "-", "*", "/", "^", " ", ","]), inner.clone())
                .prop_map(|(a, op, b)| format!("{a}{op}{b}")),
            inner.clone().prop_map(|a| format!("({a}")),
            inner.prop_map(|a| format!("{a})")),
        ]
    })
}

/// A TOML value, valid or not for the key it lands on.
fn value() -> impl Strategy<Value = String> {
    prop_oneof![
        select(vec![
            "0", "-0.0", "-1", "1", "1e308", "-1e308", "1e-308", "5e-324", "1.7976931348623157e308", "nan", "-nan",
            "inf", "-inf", "\"NaN\"", "\"inf\"", "99999999999999999999", "9223372036854775807", "-9223372036854775808",
            "18446744073709551616", "true", "\"\"", "\"text\"", "[]", "[1, 2]", "[0, 1e308]", "[\"a\"]", "{}",
            "{ a = 1 }", "\"none\"", "\"mps\"", "\"dmf-surface\"", "\"periodic\"", "\"implicit\"", "\"aitken\"",
            "1979-05-27", "[[1]]", "0x10", "1_000",
        ])
        .prop_map(str::to_string),
        any::<f64>().prop_map(|v| format!("{v:e}")),
        (-1e6f64..1e6).prop_map(|v| v.to_string()),
        any::<i64>().prop_map(|v| v.to_string()),
        any::<u32>().prop_map(|v| v.to_string()),
        formula().prop_map(|f| format!("\"{f}\"")),
    ]
}

/// One edit of a scene's text, at a line chosen by the index.
#[derive(Debug, Clone)]
enum Edit {
    Delete(Index),
    Duplicate(Index),
    /// Give the `key = value` line the value.
    SetValue(Index, String),
    /// A new line `key = value` (the key's last part), or a bare piece of text.
    Insert(Index, String),
}

fn edit() -> impl Strategy<Value = Edit> {
    let leaf = select(key_paths().clone()).prop_map(|k| k.rsplit('.').next().unwrap_or_default().to_string());
    prop_oneof![
        any::<Index>().prop_map(Edit::Delete),
        any::<Index>().prop_map(Edit::Duplicate),
        (any::<Index>(), value()).prop_map(|(i, v)| Edit::SetValue(i, v)),
        (any::<Index>(), leaf, value()).prop_map(|(i, k, v)| Edit::Insert(i, format!("{k} = {v}"))),
        (any::<Index>(), select(vec!["[membrane]", "[[fluid.blocks]]", "[fluid]", "=", "[time", "x = [0, 1]"]))
            .prop_map(|(i, t)| Edit::Insert(i, t.to_string())),
    ]
}

fn apply(text: &str, edits: &[Edit]) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    for e in edits {
        if lines.is_empty() {
            break;
        }
        match e {
            Edit::Delete(i) => {
                lines.remove(i.index(lines.len()));
            }
            Edit::Duplicate(i) => {
                let at = i.index(lines.len());
                lines.insert(at, lines[at].clone());
            }
            Edit::SetValue(i, v) => {
                let at = i.index(lines.len());
                if let Some((key, _)) = lines[at].split_once('=') {
                    lines[at] = format!("{}= {v}", key);
                }
            }
            Edit::Insert(i, line) => {
                let at = i.index(lines.len() + 1);
                lines.insert(at, line.clone());
            }
        }
    }
    lines.join("\n")
}

/// A key path without its list indices: `fluid.blocks[0].x` -> `fluid.blocks.x`.
fn unindexed(key: &str) -> String {
    let mut out = String::new();
    let mut in_index = false;
    for c in key.chars() {
        match c {
            '[' => in_index = true,
            ']' => in_index = false,
            c if !in_index => out.push(c),
            _ => {}
        }
    }
    out
}

/// Every rejection names a key, or a line of the file. The key is an override as written
/// (a malformed one), a key the scenes have, or an unknown one in a section they have (or at
/// the top of the file): never a value, and never a path that runs through a value.
fn names_a_key_or_line(message: &str, overrides: &[String]) -> bool {
    static PATHS: OnceLock<(BTreeSet<String>, BTreeSet<String>)> = OnceLock::new();
    let (leaves, sections) = PATHS.get_or_init(|| {
        let leaves: BTreeSet<String> = key_paths().iter().map(|k| unindexed(k)).collect();
        let mut sections: BTreeSet<String> = BTreeSet::from([String::new()]);
        for leaf in &leaves {
            let mut path = leaf.as_str();
            while let Some((parent, _)) = path.rsplit_once('.') {
                sections.insert(parent.to_string());
                path = parent;
            }
        }
        (leaves, sections)
    });
    if message.contains(" at line ") {
        return true;
    }
    let Some((_, rest)) = message.split_once("key `") else {
        return false;
    };
    let key = rest.split('`').next().unwrap_or_default();
    if key.is_empty() {
        return false;
    }
    let plain = unindexed(key);
    let parent = plain.rsplit_once('.').map_or("", |(p, _)| p);
    overrides.iter().any(|o| o.starts_with(key))
        || leaves.contains(&plain)
        || sections.contains(&plain)
        || sections.contains(parent)
}

/// Load `text` with `overrides` as `cosim` does; check the properties.
fn check(name: &str, text: &str, overrides: &[String]) -> Result<(), TestCaseError> {
    match cosim::parse_scene(name, text, overrides) {
        Err(e) => {
            let message = e.to_string();
            prop_assert!(e.exit_code() == cosim::BAD_INPUT, "not bad input: {message}");
            prop_assert!(names_a_key_or_line(&message, overrides), "names no key or line: {message}");
        }
        Ok(scene) => {
            let resolved = scene.to_toml();
            let again = cosim::parse_scene(name, &resolved, &[] as &[&str]);
            prop_assert!(again.is_ok(), "accepted, but its resolved TOML is refused: {:?}\n{resolved}", again.err());
            prop_assert!(!holds_non_finite(&resolved), "accepted with a non-finite number:\n{resolved}");
            let again = again.unwrap().to_toml();
            prop_assert_eq!(again, resolved, "accepted, but its resolved TOML loads to another scene");
            let _ = cosim::describe(&scene);
        }
    }
    Ok(())
}

/// Whether TOML text holds a NaN or an infinity as a value (TOML writes them `nan`, `inf`;
/// quoted text, a formula, does not count).
fn holds_non_finite(text: &str) -> bool {
    text.lines().any(|line| {
        let unquoted: String = line.split('"').step_by(2).collect();
        unquoted
            .split(|c: char| c.is_whitespace() || "=[],{}".contains(c))
            .any(|w| matches!(w.trim_start_matches(['+', '-']), "nan" | "inf"))
    })
}

fn overrides() -> impl Strategy<Value = Vec<String>> {
    let one = prop_oneof![
        4 => (select(key_paths().clone()), value()).prop_map(|(k, v)| format!("{k}={v}")),
        1 => select(vec!["membrane.sigma", "=1", "time..dt=1", "time.dt.x=1", "membrane", "fluid.blocks.x=1", " = "])
            .prop_map(str::to_string),
    ];
    prop::collection::vec(one, 0..3)
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: CASES,
        // Failures are kept as named regression tests below, not in a file beside the tests.
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn mutated_scenes_and_overrides_are_loaded_or_refused_by_key(
        scene in 0..BUILT_IN.len(),
        edits in prop::collection::vec(edit(), 0..4),
        sets in overrides(),
    ) {
        let (name, text) = BUILT_IN[scene];
        check(name, &apply(text, &edits), &sets)?;
    }
}
