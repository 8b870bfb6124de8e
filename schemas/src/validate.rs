//! Semantic checks shared by the record modules: finite coordinates, unit quaternions and times
//! that must not run backwards. Each check returns a [`SchemaError`] naming row and field.

use std::fmt::Display;

use crate::error::SchemaError;

/// Largest accepted deviation of a stored quaternion's norm from 1.
///
/// Loose enough for f32 round-off of normalised quaternions, tight enough to catch unnormalised
/// or zero quaternions and swapped-in Euler angles.
pub const QUATERNION_NORM_TOLERANCE: f64 = 1e-3;

/// Euclidean norm of a quaternion stored xyzw (the order does not matter for the norm).
pub fn quaternion_norm(q: [f64; 4]) -> f64 {
    q.iter().map(|c| c * c).sum::<f64>().sqrt()
}

/// Whether `q` is finite and within [`QUATERNION_NORM_TOLERANCE`] of unit norm.
pub fn is_unit_quaternion(q: [f64; 4]) -> bool {
    q.iter().all(|c| c.is_finite()) && (quaternion_norm(q) - 1.0).abs() <= QUATERNION_NORM_TOLERANCE
}

/// Fails on the first non-finite component, naming it `field[k]`.
pub(crate) fn finite(
    table: &'static str,
    row: usize,
    field: &dyn Fn() -> String,
    values: &[f64],
) -> Result<(), SchemaError> {
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(k) => Err(SchemaError::NonFinite {
            table,
            row,
            field: format!("{}[{k}]", field()),
            value: values[k],
        }),
    }
}

/// Fails on a single non-finite number, naming it `field`.
pub(crate) fn finite_scalar(
    table: &'static str,
    row: usize,
    field: &str,
    value: f64,
) -> Result<(), SchemaError> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(SchemaError::NonFinite { table, row, field: field.to_string(), value })
    }
}

/// Fails unless `q` (xyzw) is finite and of unit norm.
pub(crate) fn unit_quaternion(
    table: &'static str,
    row: usize,
    field: &dyn Fn() -> String,
    q: [f64; 4],
) -> Result<(), SchemaError> {
    finite(table, row, field, &q)?;
    let norm = quaternion_norm(q);
    if (norm - 1.0).abs() <= QUATERNION_NORM_TOLERANCE {
        Ok(())
    } else {
        Err(SchemaError::NonUnitQuaternion {
            table,
            row,
            field: field(),
            norm,
            tolerance: QUATERNION_NORM_TOLERANCE,
        })
    }
}

/// Fails if `current` is below `previous` (or equal to it when `strict`).
pub(crate) fn monotonic<T: PartialOrd + Display>(
    table: &'static str,
    row: usize,
    field: &str,
    previous: T,
    current: T,
    strict: bool,
) -> Result<(), SchemaError> {
    let ok = if strict { current > previous } else { current >= previous };
    if ok {
        Ok(())
    } else {
        Err(SchemaError::NonMonotonic {
            table,
            row,
            field: field.to_string(),
            previous: previous.to_string(),
            current: current.to_string(),
            expected: if strict { "strictly increasing" } else { "non-decreasing" },
        })
    }
}

/// Fails unless `ok`, reporting `value` as outside `expected`.
pub(crate) fn require(
    ok: bool,
    table: &'static str,
    row: usize,
    field: &str,
    value: impl Display,
    expected: &str,
) -> Result<(), SchemaError> {
    if ok {
        Ok(())
    } else {
        Err(SchemaError::InvalidValue {
            table,
            row,
            field: field.to_string(),
            value: value.to_string(),
            expected: expected.to_string(),
        })
    }
}

/// Widens an f32 array to f64 for the checks above.
pub(crate) fn wide<const N: usize>(v: [f32; N]) -> [f64; N] {
    v.map(f64::from)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_quaternion_accepts_normalised_and_rejects_scaled() {
        let h = std::f64::consts::FRAC_1_SQRT_2;
        assert!(is_unit_quaternion([0.0, h, 0.0, h]));
        assert!(!is_unit_quaternion([0.0, 0.0, 0.0, 0.0]));
        assert!(!is_unit_quaternion([0.0, 0.0, 0.0, 1.01]));
        assert!(!is_unit_quaternion([f64::NAN, 0.0, 0.0, 1.0]));
        assert!((quaternion_norm([1.0, 2.0, 2.0, 4.0]) - 5.0).abs() < 1e-12);
    }

    #[test]
    fn monotonic_strictness() {
        assert!(monotonic("t", 1, "f", 3, 3, false).is_ok());
        assert!(monotonic("t", 1, "f", 3, 3, true).is_err());
        assert!(monotonic("t", 1, "f", 3, 2, false).is_err());
    }
}
