//! docs/protocol.md is the protocol's specification: its tables are read here and checked
//! against the Rust types (field offsets, sizes, types; header sizes, alignments and iceoryx2
//! type names), the kinds and constants, the service settings, and the payload layout
//! functions and name lists, so that the page and the code cannot drift apart.

use iceoryx2::prelude::ZeroCopySend;
use schemas::services;
use schemas::wire::{layout, Command, CommandKind, Reply, ReplyKind, FLAG_SNAPSHOT, PROTOCOL_VERSION, TEXT_CAPACITY};
use std::mem::{align_of, offset_of, size_of};

const SPEC: &str = include_str!("../docs/protocol.md");

/// The data rows of the table with the header `columns` in the section (up to the next
/// heading) whose heading starts with `heading`, cells trimmed and without backticks.
fn table(heading: &str, columns: &[&str]) -> Vec<Vec<String>> {
    let is_heading = |l: &str| l.starts_with('#');
    let mut lines = SPEC
        .lines()
        .skip_while(|l| !(is_heading(l) && l.trim_start_matches('#').trim().starts_with(heading)));
    assert!(lines.next().is_some(), "docs/protocol.md has no heading `{heading}`");
    let cells = |l: &str| -> Vec<String> {
        let inner = l.trim().trim_start_matches('|').trim_end_matches('|');
        inner.split('|').map(|c| c.trim().replace('`', "")).collect()
    };
    let section: Vec<&str> = lines.take_while(|l| !is_heading(l)).collect();
    let start = section
        .iter()
        .position(|l| l.starts_with('|') && cells(l) == columns)
        .unwrap_or_else(|| panic!("no table {columns:?} under `{heading}`"));
    section[start + 1..]
        .iter()
        .take_while(|l| l.starts_with('|'))
        .map(|l| cells(l))
        .filter(|r| !r.iter().all(|c| c.chars().all(|ch| ch == '-')))
        .collect()
}

fn number(cell: &str) -> usize {
    cell.parse().unwrap_or_else(|_| panic!("`{cell}` is not a number"))
}

/// A length or offset in values, `2N + 24 + V + 3K`: its constant and its N, V, K coefficients.
fn expr(cell: &str) -> [usize; 4] {
    let mut e = [0; 4];
    for term in cell.split('+').map(str::trim) {
        let (slot, coefficient) = match term.char_indices().last() {
            Some((i, c @ ('N' | 'V' | 'K'))) => (1 + "NVK".find(c).unwrap(), &term[..i]),
            _ => (0, term),
        };
        e[slot] += if coefficient.is_empty() && slot > 0 { 1 } else { number(coefficient) };
    }
    e
}

fn at(e: [usize; 4], n: usize, v: usize, k: usize) -> usize {
    e[0] + e[1] * n + e[2] * v + e[3] * k
}

fn add(a: [usize; 4], b: [usize; 4]) -> [usize; 4] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2], a[3] + b[3]]
}

/// (name, offset, size, type) of every field of a header, in declaration order; the
/// destructuring makes the list exhaustive (a new field stops the build here).
macro_rules! fields {
    ($t:ident { $($f:ident),* $(,)? }) => {{
        let value = $t::default();
        let $t { $($f: _),* } = value;
        vec![$((
            stringify!($f).to_string(),
            offset_of!($t, $f),
            std::mem::size_of_val(&value.$f),
            std::any::type_name_of_val(&value.$f).to_string(),
        )),*]
    }};
}

/// The header's table tiles its bytes: fields as in Rust, padding rows between or after.
fn check_header(heading: &str, rust: Vec<(String, usize, usize, String)>, size: usize) {
    let rows = table(heading, &["offset", "size", "type", "field", "meaning"]);
    let mut end = 0;
    for r in &rows {
        let (offset, bytes) = (number(&r[0]), number(&r[1]));
        assert_eq!(offset, end, "{heading}: `{}` does not start where the row before ends", r[3]);
        end = offset + bytes;
    }
    assert_eq!(end, size, "{heading}: the rows cover {end} bytes, the type has {size}");
    let documented: Vec<(String, usize, usize, String)> = rows
        .iter()
        .filter(|r| r[3] != "(padding)")
        .map(|r| (r[3].clone(), number(&r[0]), number(&r[1]), r[2].clone()))
        .collect();
    assert_eq!(documented, rust, "{heading}: (field, offset, size, type) as documented and in Rust");
}

#[test]
fn the_headers_are_laid_out_as_documented() {
    check_header(
        "`Command`",
        fields!(Command { kind, iteration, flags, reserved, step, t, dt }),
        size_of::<Command>(),
    );
    check_header(
        "`Reply`",
        fields!(Reply { kind, value, step, t, text_len, text }),
        size_of::<Reply>(),
    );
    let rows = table("Headers", &["header", "iceoryx2 type name", "size", "alignment"]);
    // SAFETY: type_name only reads the name the derive gave the type.
    let rust = unsafe {
        [
            ("Command", <Command as ZeroCopySend>::type_name(), size_of::<Command>(), align_of::<Command>()),
            ("Reply", <Reply as ZeroCopySend>::type_name(), size_of::<Reply>(), align_of::<Reply>()),
        ]
    };
    assert_eq!(rows.len(), rust.len());
    for (r, (name, type_name, size, align)) in rows.iter().zip(rust) {
        assert_eq!(
            (r[0].as_str(), r[1].as_str(), number(&r[2]), number(&r[3])),
            (name, type_name, size, align)
        );
    }
}

#[test]
fn kinds_and_constants_are_as_documented() {
    let rows = table("Constants", &["kind", "name", "value"]);
    let listed = |kind: &str| -> Vec<(String, u32)> {
        rows.iter()
            .filter(|r| r[0] == kind)
            .map(|r| (r[1].clone(), number(&r[2]) as u32))
            .collect()
    };
    let named = |v: u32, name: Option<String>| name.map(|n| (n, v));
    let commands: Vec<_> = (0..64)
        .filter_map(|v| named(v, CommandKind::from_u32(v).map(|k| format!("{k:?}"))))
        .collect();
    let replies: Vec<_> = (0..64)
        .filter_map(|v| named(v, ReplyKind::from_u32(v).map(|k| format!("{k:?}"))))
        .collect();
    assert_eq!(listed("Command.kind"), commands);
    assert_eq!(listed("Reply.kind"), replies);
    let constants = [
        ("PROTOCOL_VERSION".to_string(), PROTOCOL_VERSION),
        ("FLAG_SNAPSHOT".to_string(), FLAG_SNAPSHOT),
        ("TEXT_CAPACITY".to_string(), TEXT_CAPACITY as u32),
    ];
    assert_eq!(listed("constant"), constants);
}

#[test]
fn the_services_and_their_settings_are_as_documented() {
    let rows = table("Services", &["service", "pattern", "from", "header", "payload"]);
    let names: Vec<&str> = rows.iter().map(|r| r[0].as_str()).collect();
    let rust: Vec<String> = ["cmd", "reply", "cmd-ev", "reply-ev"]
        .iter()
        .map(|w| services::service_name("<run>", "<role>", w))
        .collect();
    assert_eq!(names, rust);
    // SAFETY: as above.
    let headers = unsafe { [<Command as ZeroCopySend>::type_name(), <Reply as ZeroCopySend>::type_name()] };
    assert_eq!([rows[0][3].as_str(), rows[1][3].as_str()], headers);

    let settings = table("Services", &["setting", "value", "iceoryx2 call"]);
    let mut calls: Vec<(&str, usize)> = settings.iter().map(|r| (r[2].as_str(), number(&r[1]))).collect();
    calls.sort();
    let mut rust = vec![
        ("max_publishers", services::MAX_PUBLISHERS),
        ("max_subscribers", services::MAX_SUBSCRIBERS),
        ("history_size", services::HISTORY_SIZE),
        ("subscriber_max_buffer_size", services::BUFFER_SIZE),
        ("buffer_size", services::BUFFER_SIZE),
        ("max_loaned_samples", services::MAX_LOANED_SAMPLES),
        ("max_notifiers", services::MAX_NOTIFIERS),
        ("max_listeners", services::MAX_LISTENERS),
    ];
    rust.sort();
    assert_eq!(calls, rust);
}

/// The rows of a payload's table: contiguous from 0; their total; (name, length) of each.
fn payload(heading: &str) -> ([usize; 4], Vec<(String, [usize; 4])>) {
    let rows = table(heading, &["offset", "length", "values", "meaning"]);
    let mut end = [0; 4];
    let mut out = Vec::new();
    for r in rows {
        assert_eq!(expr(&r[0]), end, "{heading}: `{}` does not start where the row before ends", r[2]);
        let length = expr(&r[1]);
        end = add(end, length);
        out.push((r[2].clone(), length));
    }
    (end, out)
}

#[test]
fn the_payloads_are_laid_out_as_the_layout_functions_say() {
    let lengths = table("Payloads", &["role", "message", "length"]);
    let length = |role: &str, message: &str| -> [usize; 4] {
        let row = lengths.iter().find(|r| r[0] == role && r[1] == message);
        expr(&row.unwrap_or_else(|| panic!("no length of the {role} {message}"))[2])
    };
    for (n, v, k) in [(241, 0, 0), (240, 3, 952), (0, 0, 1600), (7, 1, 1)] {
        let checks = [
            ("membrane", "Hello", n),
            ("membrane", "Advance", layout::membrane_in_len(n)),
            ("membrane", "State", layout::membrane_out_len(n)),
            ("fluid", "Hello", layout::FluidHello::NAMES.len()),
            ("fluid", "Advance", layout::fluid_in_len(n)),
            ("fluid", "State", layout::fluid_out_len(n, v, None)),
            ("fluid", "State with snapshot", layout::fluid_out_len(n, v, Some(k))),
        ];
        assert_eq!(checks.len(), lengths.len(), "every payload length is checked");
        for (role, message, rust) in checks {
            assert_eq!(at(length(role, message), n, v, k), rust, "{role} {message} (N {n}, V {v}, K {k})");
        }
    }

    // Each payload's table: its total as the lengths table says, and its values in order,
    // each of its length.
    let (one, n_only, v_only, k_only) = ([1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]);
    let each = |names: &[&str], length: [usize; 4]| -> Vec<(String, [usize; 4])> {
        names.iter().map(|n| (n.to_string(), length)).collect()
    };
    let layouts = [
        ("Membrane Hello", "membrane", "Hello", each(&["x"], n_only)),
        ("Membrane Advance", "membrane", "Advance", each(&["f_p", "f_v"], n_only)),
        (
            "Membrane State",
            "membrane",
            "State",
            [each(&["eta", "eta_t"], n_only), each(layout::MembraneScalars::NAMES, one)].concat(),
        ),
        ("Fluid Hello", "fluid", "Hello", each(layout::FluidHello::NAMES, one)),
        ("Fluid Advance", "fluid", "Advance", each(&["eta", "eta_t"], n_only)),
        (
            "Fluid State",
            "fluid",
            "State with snapshot",
            [
                each(&["f_p", "f_v"], n_only),
                each(layout::FluidScalars::NAMES, one),
                each(&["valves"], v_only),
                each(&layout::PARTICLE_FIELDS, k_only),
            ]
            .concat(),
        ),
    ];
    for (heading, role, message, values) in layouts {
        let (total, documented) = payload(heading);
        assert_eq!(total, length(role, message), "{heading}: the total");
        assert_eq!(documented, values, "{heading}: (value, length) in order");
    }
    let (_, fluid) = payload("Fluid State");
    let without: [usize; 4] = fluid
        .iter()
        .take_while(|r| r.1 != k_only)
        .fold([0; 4], |e, r| add(e, r.1));
    assert_eq!(without, length("fluid", "State"), "the snapshot comes last");
}
