//! Field expressions of x, y, z and t (boundary values, initial conditions,
//! body loads), written in configs as a number or a string such as
//! `"100 * 5 * (1e-3 - y) * y"`. Parsing is exmex's; this module fixes the
//! variable names and turns unknown names into clear errors.

use exmex::prelude::*;
use exmex::{literal_matcher_from_pattern, FloatOpsFactory, MatchLiteral};
use serde::{Deserialize, Deserializer};

// exmex's default literals have no exponent; configs are full of 1e-3.
literal_matcher_from_pattern!(
    ScientificLiteral,
    r"^([0-9]+\.?[0-9]*|\.[0-9]+)([eE][+-]?[0-9]+)?"
);

type Compiled = FlatEx<f64, FloatOpsFactory<f64>, ScientificLiteral>;

/// The variables an expression may use, in the order `eval` takes them.
pub const VARIABLES: [&str; 4] = ["x", "y", "z", "t"];

/// A parsed scalar expression of (x, y, z, t).
#[derive(Clone, Debug)]
pub struct Expr {
    source: String,
    kind: ExprKind,
}

#[derive(Clone, Debug)]
enum ExprKind {
    Constant(f64),
    /// The compiled expression and, for each of its variables in exmex's
    /// (alphabetical) order, the slot in (x, y, z, t).
    Compiled(Box<Compiled>, Vec<usize>),
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ExprError {
    #[error("cannot parse expression `{text}`: {reason}")]
    Parse { text: String, reason: String },
    #[error("expression `{text}` uses unknown variable `{name}` (allowed: x, y, z, t)")]
    UnknownVariable { text: String, name: String },
}

impl Expr {
    pub fn constant(value: f64) -> Self {
        Expr {
            source: value.to_string(),
            kind: ExprKind::Constant(value),
        }
    }

    pub fn parse(text: &str) -> Result<Self, ExprError> {
        let flat = Compiled::parse(text).map_err(|e| ExprError::Parse {
            text: text.to_string(),
            reason: e.to_string(),
        })?;
        let mut slots = Vec::new();
        for name in flat.var_names() {
            match VARIABLES.iter().position(|v| v == name) {
                Some(i) => slots.push(i),
                None => {
                    return Err(ExprError::UnknownVariable {
                        text: text.to_string(),
                        name: name.clone(),
                    })
                }
            }
        }
        let kind = if slots.is_empty() {
            let value = flat.eval(&[]).map_err(|e| ExprError::Parse {
                text: text.to_string(),
                reason: e.to_string(),
            })?;
            ExprKind::Constant(value)
        } else {
            ExprKind::Compiled(Box::new(flat), slots)
        };
        Ok(Expr {
            source: text.to_string(),
            kind,
        })
    }

    /// Evaluate at point `x` and time `t`.
    pub fn eval(&self, x: [f64; 3], t: f64) -> f64 {
        match &self.kind {
            ExprKind::Constant(v) => *v,
            ExprKind::Compiled(flat, slots) => {
                let all = [x[0], x[1], x[2], t];
                let mut args = [0.0; 4];
                for (a, &s) in args.iter_mut().zip(slots) {
                    *a = all[s];
                }
                // Arity and names were checked at parse time, so evaluation
                // of the default float operators cannot fail; a domain error
                // (sqrt(-1)) gives NaN, which the solvers catch.
                flat.eval(&args[..slots.len()]).unwrap_or(f64::NAN)
            }
        }
    }

    pub fn source(&self) -> &str {
        &self.source
    }

    /// The value if the expression depends on no variable.
    pub fn as_constant(&self) -> Option<f64> {
        match self.kind {
            ExprKind::Constant(v) => Some(v),
            ExprKind::Compiled(..) => None,
        }
    }

    pub fn depends_on_time(&self) -> bool {
        match &self.kind {
            ExprKind::Constant(_) => false,
            ExprKind::Compiled(_, slots) => slots.contains(&3),
        }
    }
}

impl Default for Expr {
    fn default() -> Self {
        Expr::constant(0.0)
    }
}

impl<'de> Deserialize<'de> for Expr {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Spec {
            Number(f64),
            Integer(i64),
            Text(String),
        }
        match Spec::deserialize(d)? {
            Spec::Number(v) => Ok(Expr::constant(v)),
            Spec::Integer(v) => Ok(Expr::constant(v as f64)),
            Spec::Text(s) => Expr::parse(&s).map_err(serde::de::Error::custom),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn evaluates_variables_in_any_order() {
        let e = Expr::parse("t * 10 + 100 * 5 * (1e-3 - y) * y + 0 * x + 2.5E+1 - 25").unwrap();
        let v = e.eval([0.3, 5e-4, 0.0], 2.0);
        assert!((v - (20.0 + 500.0 * 5e-4 * 5e-4)).abs() < 1e-12);
        assert!(e.depends_on_time());
        let c = Expr::parse("2 * PI").unwrap();
        assert_eq!(c.as_constant(), Some(2.0 * std::f64::consts::PI));
        assert!(
            (Expr::parse("sin(x)^2 + cos(x)^2")
                .unwrap()
                .eval([0.7, 0.0, 0.0], 0.0)
                - 1.0)
                .abs()
                < 1e-14
        );
    }

    #[test]
    fn rejects_unknown_names_and_bad_syntax() {
        assert!(matches!(
            Expr::parse("x + w"),
            Err(ExprError::UnknownVariable { ref name, .. }) if name == "w"
        ));
        assert!(matches!(
            Expr::parse("3 * (x"),
            Err(ExprError::Parse { .. })
        ));
    }

    #[test]
    fn deserializes_numbers_and_strings() {
        #[derive(Deserialize)]
        struct S {
            a: Expr,
            b: Expr,
            c: Expr,
        }
        let s: S = toml::from_str("a = 1.5\nb = 2\nc = \"x * 2\"").unwrap();
        assert_eq!(s.a.as_constant(), Some(1.5));
        assert_eq!(s.b.as_constant(), Some(2.0));
        assert_eq!(s.c.eval([3.0, 0.0, 0.0], 0.0), 6.0);
        assert!(toml::from_str::<S>("a = 1\nb = 2\nc = \"q\"").is_err());
    }
}
