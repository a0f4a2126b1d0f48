//! Errors found while validating an arm or a scenario.

/// A number as an error message shows it: as Rust prints it when that is short (`0.5`, `650`,
/// `-1`), in exponent form otherwise (`1e300` rather than 301 digits, `1e-9` rather than
/// `0.000000001`), so that a message stays one readable line whatever was typed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Short(pub f64);

impl std::fmt::Display for Short {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let plain = self.0.to_string();
        if plain.len() <= 10 {
            f.write_str(&plain)
        } else {
            write!(f, "{:e}", self.0)
        }
    }
}

/// A parameter that cannot describe a physical arm. Field names are those of the scenario file;
/// indices in them are 1-based (`booms[2].length` is the second boom).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelError {
    /// A number outside its allowed range.
    #[error("{field} = {}: expected {expected}", Short(*value))]
    OutOfRange {
        /// Field path, e.g. `booms[1].length`.
        field: String,
        /// The offending value.
        value: f64,
        /// What is allowed.
        expected: &'static str,
    },
    /// A cylinder end on a boom at an abscissa beyond the boom.
    #[error(
        "{field} = {} m lies outside boom {boom} (expected 0 <= abscissa <= {length} m)",
        Short(*abscissa)
    )]
    AttachmentOutsideBoom {
        /// Field path, e.g. `cylinders[1].rod.at`.
        field: String,
        /// Boom number, 1-based.
        boom: usize,
        /// The abscissa given (m).
        abscissa: f64,
        /// The boom length (m).
        length: f64,
    },
    /// A reference to a boom that does not exist.
    #[error("{field} = {boom}: expected a boom number from 1 to {count}")]
    NoSuchBoom {
        /// Field path.
        field: String,
        /// The number given (1-based).
        boom: usize,
        /// How many booms there are.
        count: usize,
    },
    /// A vector whose length does not match the arm.
    #[error("{field} has {found} entries: expected {expected} ({why})")]
    WrongLength {
        /// Field path.
        field: String,
        /// Entries given.
        found: usize,
        /// Entries needed.
        expected: usize,
        /// What determines the expected count.
        why: &'static str,
    },
    /// A cylinder whose two ends coincide, so its axis and Jacobian are undefined.
    #[error("cylinders[{cylinder}]: length is {} m at the initial state: expected a cylinder of nonzero length", Short(*length))]
    ZeroLengthCylinder {
        /// Cylinder number, 1-based.
        cylinder: usize,
        /// Its length (m).
        length: f64,
    },
    /// The hold forces cannot be computed for this arm.
    #[error("cannot compute hold preloads: {reason}")]
    HoldUnsolvable {
        /// Why.
        reason: String,
    },
    /// Anything else that is not allowed.
    #[error("{field}: {message}")]
    Invalid {
        /// Field path.
        field: String,
        /// What is wrong and what is expected.
        message: String,
    },
}

/// Check that `value` is finite and > 0.
pub(crate) fn positive(field: impl Into<String>, value: f64) -> Result<(), ModelError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(ModelError::OutOfRange {
            field: field.into(),
            value,
            expected: "a finite number > 0",
        })
    }
}

/// Check that `value` is finite and >= 0.
pub(crate) fn non_negative(field: impl Into<String>, value: f64) -> Result<(), ModelError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(ModelError::OutOfRange {
            field: field.into(),
            value,
            expected: "a finite number >= 0",
        })
    }
}

/// Check that `value` is finite.
pub(crate) fn finite(field: impl Into<String>, value: f64) -> Result<(), ModelError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(ModelError::OutOfRange {
            field: field.into(),
            value,
            expected: "a finite number",
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_in_messages_are_short() {
        for (x, shown) in [
            (0.5, "0.5"),
            (650.0, "650"),
            (-1.0, "-1"),
            (1e300, "1e300"),
            (1e-9, "1e-9"),
            (123456.789, "123456.789"),
            (1234567.891234, "1.234567891234e6"),
            (f64::NAN, "NaN"),
            (f64::INFINITY, "inf"),
        ] {
            assert_eq!(Short(x).to_string(), shown);
        }
        let e = ModelError::OutOfRange {
            field: "cylinders[1].rod.at".into(),
            value: 1e300,
            expected: "a finite number",
        };
        assert_eq!(
            e.to_string(),
            "cylinders[1].rod.at = 1e300: expected a finite number"
        );
    }
}
