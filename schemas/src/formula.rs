//! Formulas in scene files (`eta0 = "1 + 0.1*sin(2*pi*x/L)"`), compiled once and evaluated per node.
//!
//! Parsing is exmex's (sin, cos, tan, exp, ln, log, sqrt, abs, min, max, atan2, tanh, floor,
//! `^` for powers, ...). The variables a formula may use are fixed by the key it belongs to;
//! `pi` and `L` (the membrane length) are always bound. Numbers are written as in TOML or
//! Rust: `2`, `0.5`, `.5`, `5.`, `1e6`, `2.5E-3`.

use exmex::prelude::*;
use exmex::{literal_matcher_from_pattern, FloatOpsFactory, MatchLiteral};

// exmex's own literals are `1`, `1.5` and `.5`: it reads `1e6` as `1` times a variable `e6`.
literal_matcher_from_pattern!(
    NumberLiteral,
    r"^(([0-9]+(\.[0-9]*)?|\.[0-9]+)([eE][+-]?[0-9]+)?)"
);

type Expr = FlatEx<f64, FloatOpsFactory<f64>, NumberLiteral>;

/// A compiled formula with its variables resolved to slots of a caller-supplied argument list.
#[derive(Debug, Clone)]
pub struct Formula {
    source: String,
    expr: Expr,
    /// For each exmex variable (sorted by name), the index in the caller's argument list.
    slots: Vec<usize>,
    /// The formula uses none of the caller's variables (only constants).
    constant: Option<f64>,
}

impl Formula {
    /// Compile `source`, allowing the variables `names` (their values come in that order to
    /// [`Formula::eval`]). Unknown variables and parse failures are errors naming the problem.
    pub fn compile(source: &str, names: &[&str]) -> Result<Self, String> {
        let expr = Expr::parse(source).map_err(|e| {
            let e = e.to_string();
            // exmex's words for two operands side by side (`2x`, `2 3`): say it plainly.
            if e.contains("one more node than op") {
                format!(
                    "cannot parse formula `{source}`: two values stand side by side with no operator between \
                     them (write `2*x`, not `2x`; numbers are written 2, 0.5, .5, 1e6, 2.5E-3)"
                )
            } else {
                format!("cannot parse formula `{source}`: {e}")
            }
        })?;
        let mut slots = Vec::with_capacity(expr.var_names().len());
        for var in expr.var_names() {
            match names.iter().position(|n| n == var) {
                Some(i) => slots.push(i),
                None => {
                    return Err(format!(
                        "formula `{source}` uses unknown variable `{var}`; allowed: {}",
                        names.join(", ")
                    ))
                }
            }
        }
        let constant = if slots.is_empty() {
            let v = expr
                .eval(&[])
                .map_err(|e| format!("cannot evaluate formula `{source}`: {e}"))?;
            Some(v)
        } else {
            None
        };
        Ok(Self {
            source: source.to_string(),
            expr,
            slots,
            constant,
        })
    }

    pub fn source(&self) -> &str {
        &self.source
    }

    /// The value, if the formula depends on no variable at all.
    pub fn constant(&self) -> Option<f64> {
        self.constant
    }

    /// Whether the formula reads the variable at index `slot` of the caller's list.
    pub fn uses(&self, slot: usize) -> bool {
        self.slots.contains(&slot)
    }

    /// Evaluate with `args` in the order given to [`Formula::compile`]. Non-finite results are errors.
    pub fn eval(&self, args: &[f64]) -> Result<f64, String> {
        let v = match self.constant {
            Some(c) => c,
            None => {
                let mut vals = [0.0f64; 8];
                let n = self.slots.len().min(vals.len());
                for (v, &s) in vals.iter_mut().zip(&self.slots) {
                    *v = args[s];
                }
                self.expr
                    .eval(&vals[..n])
                    .map_err(|e| format!("cannot evaluate formula `{}`: {e}", self.source))?
            }
        };
        if v.is_finite() {
            Ok(v)
        } else if self.slots.is_empty() {
            Err(format!("formula `{}` evaluates to {v}", self.source))
        } else {
            Err(format!("formula `{}` evaluates to {v} at {}", self.source, self.describe(args)))
        }
    }

    /// The variables the formula reads, with their values: `x = 0.5, t = 0`.
    fn describe(&self, args: &[f64]) -> String {
        let names = self.expr.var_names();
        let at: Vec<String> = names.iter().zip(&self.slots).map(|(n, &s)| format!("{n} = {}", args[s])).collect();
        at.join(", ")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn variables_bind_by_name_not_by_position() {
        let f = Formula::compile("x + 10*t", &["t", "x"]).unwrap();
        assert_eq!(f.eval(&[2.0, 3.0]).unwrap(), 23.0);
    }

    #[test]
    fn unknown_variable_is_named() {
        let e = Formula::compile("y + 1", &["x"]).unwrap_err();
        assert!(e.contains("`y`"), "{e}");
    }

    #[test]
    fn nan_result_is_an_error_naming_the_variables_it_read() {
        let f = Formula::compile("sqrt(x)", &["t", "x", "L"]).unwrap();
        let e = f.eval(&[3.0, -1.0, 2.0]).unwrap_err();
        assert_eq!(e, "formula `sqrt(x)` evaluates to NaN at x = -1");
        let f = Formula::compile("exp(1000*x*t)", &["t", "x"]).unwrap();
        assert_eq!(f.eval(&[2.0, 1.0]).unwrap_err(), "formula `exp(1000*x*t)` evaluates to inf at t = 2, x = 1");
        let e = Formula::compile("1e200*1e200", &["x"]).unwrap().eval(&[0.0]).unwrap_err();
        assert_eq!(e, "formula `1e200*1e200` evaluates to inf");
    }

    #[test]
    fn every_way_of_writing_a_number_parses() {
        for (text, value) in [
            ("1e6", 1e6),
            ("2.5E-3", 2.5e-3),
            ("1e+2", 100.0),
            (".5", 0.5),
            ("5.", 5.0),
            ("3", 3.0),
            ("0.25", 0.25),
            ("1.5e1", 15.0),
        ] {
            let f = Formula::compile(text, &["x"]).unwrap_or_else(|e| panic!("{text}: {e}"));
            assert_eq!(f.constant(), Some(value), "{text}");
        }
        let f = Formula::compile("1e6*x - 2.5E-3 + .5*exp(-x/1e-1)", &["x"]).unwrap();
        let x: f64 = 0.2;
        assert_eq!(f.eval(&[x]).unwrap(), 1e6 * x - 2.5e-3 + 0.5 * (-x / 1e-1).exp());
    }

    #[test]
    fn an_exponent_without_digits_is_refused() {
        // `2e` is no number: `2` and a variable `e` side by side.
        let e = Formula::compile("2e*x", &["x"]).unwrap_err();
        assert!(e.contains("no operator between"), "{e}");
        let e = Formula::compile("2x", &["x"]).unwrap_err();
        assert!(e.contains("write `2*x`"), "{e}");
    }

    #[test]
    fn constants_fold() {
        let f = Formula::compile("2*3", &["x"]).unwrap();
        assert_eq!(f.constant(), Some(6.0));
    }
}
