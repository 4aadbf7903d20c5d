//! Built-in scenes, shipped inside the binary, and how a SCENE argument is resolved.

use crate::Error;
use std::path::Path;

/// (name, TOML text) of every built-in scene.
pub const BUILT_IN: &[(&str, &str)] = &[
    ("pump", include_str!("scenes/pump.toml")),
    ("glass", include_str!("scenes/glass.toml")),
    ("membrane-wave", include_str!("scenes/membrane-wave.toml")),
    ("membrane-wave-light", include_str!("scenes/membrane-wave-light.toml")),
    ("glass-membrane", include_str!("scenes/glass-membrane.toml")),
    ("string", include_str!("scenes/string.toml")),
    ("hydrostatic", include_str!("scenes/hydrostatic.toml")),
    ("dam-break", include_str!("scenes/dam-break.toml")),
    ("poiseuille", include_str!("scenes/poiseuille.toml")),
    ("droplet-rest", include_str!("scenes/droplet-rest.toml")),
    ("droplet-slope", include_str!("scenes/droplet-slope.toml")),
    ("droplet-slope-wetted", include_str!("scenes/droplet-slope-wetted.toml")),
    ("droplet-ceiling", include_str!("scenes/droplet-ceiling.toml")),
    ("droplet-rest-mps", include_str!("scenes/droplet-rest-mps.toml")),
    ("droplet-slope-mps", include_str!("scenes/droplet-slope-mps.toml")),
];

/// The scene `cosim run` runs when none is named.
pub const DEFAULT: &str = "pump";

pub fn built_in(name: &str) -> Option<&'static str> {
    BUILT_IN.iter().find(|(n, _)| *n == name).map(|(_, t)| *t)
}

/// The name, and the title (its `title = "..."` line), of every built-in scene.
pub fn titles() -> impl Iterator<Item = (&'static str, &'static str)> {
    BUILT_IN.iter().map(|(name, text)| {
        let title = text.lines().find_map(|l| l.strip_prefix("title = ")).unwrap_or("");
        (*name, title.trim_matches('"'))
    })
}

/// The text of the built-in scene `name`.
pub fn show(name: &str) -> Result<&'static str, Error> {
    built_in(name).ok_or_else(|| Error::bad_input(format!("no built-in scene `{name}` (see `cosim scenes`)")))
}

/// What messages call the scene argument `arg`: the file, or `NAME (built-in)`.
pub fn source_name(arg: &str) -> String {
    if Path::new(arg).exists() || built_in(arg).is_none() {
        arg.to_string()
    } else {
        format!("{arg} (built-in)")
    }
}

/// A scene argument is a file if one exists at that path, else a built-in name.
/// Returns (a name for messages, [`source_name`], and the TOML text).
pub fn resolve(arg: &str) -> Result<(String, String), Error> {
    let path = Path::new(arg);
    if path.exists() {
        let text = std::fs::read_to_string(path).map_err(|e| Error::bad_input(format!("{arg}: cannot read: {e}")))?;
        return Ok((source_name(arg), text));
    }
    if let Some(text) = built_in(arg) {
        return Ok((source_name(arg), text.to_string()));
    }
    let names: Vec<&str> = BUILT_IN.iter().map(|(n, _)| *n).collect();
    Err(Error::bad_input(format!(
        "{arg}: no such file, and no built-in scene of that name (built-in: {})",
        names.join(", ")
    )))
}

/// A name for the scene's default output file.
pub fn stem(arg: &str) -> String {
    Path::new(arg)
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "run".into())
}
