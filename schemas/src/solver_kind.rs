//! What the two solver-kind enums of a scene share: a name in the file for each kind, any
//! other name standing for an outside solver.

/// For an enum with `None`, `Outside(String)`, a `BUILT_IN` list and `fn name(&self) -> &str`:
/// `from_name`, `names`, `Display` and the conversions from and to the name serde uses.
macro_rules! solver_kind_names {
    ($kind:ident) => {
        impl $kind {
            /// The kind a scene's name stands for: an unknown one is an outside solver's.
            pub fn from_name(name: &str) -> Self {
                std::iter::once(Self::None)
                    .chain(Self::BUILT_IN)
                    .find(|k| k.name() == name)
                    .unwrap_or_else(|| Self::Outside(name.into()))
            }

            /// Refuse a name that is not built in unless `command` runs it; `section` is the
            /// scene section (`membrane`, `fluid`).
            pub fn check_runnable(&self, command: &[String], section: &str, check: &crate::scene::Check) -> Result<(), crate::scene::SceneError> {
                match (self, command.is_empty()) {
                    (Self::Outside(name), true) => check.fail(
                        &format!("{section}.solver"),
                        format!(
                            "unknown {section} solver `{name}`; built-in: {}, or name an outside one with {section}.command",
                            Self::names(&Self::BUILT_IN)
                        ),
                    ),
                    _ => Ok(()),
                }
            }

            /// Names, comma separated.
            pub fn names(kinds: &[Self]) -> String {
                kinds.iter().map(|k| k.name()).collect::<Vec<_>>().join(", ")
            }
        }

        impl std::fmt::Display for $kind {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.pad(self.name())
            }
        }

        impl From<String> for $kind {
            fn from(name: String) -> Self {
                Self::from_name(&name)
            }
        }

        impl From<$kind> for String {
            fn from(kind: $kind) -> Self {
                kind.name().to_string()
            }
        }
    };
}

pub(crate) use solver_kind_names;
