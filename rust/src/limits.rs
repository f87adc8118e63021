//! Bounds on untrusted input that are not about shapes or NaN: magnitudes
//! that must survive the cast to parry's f32, and the size of what one call
//! may allocate, both checked before anything is built or allocated.
use crate::error::{Error, Result};

/// Largest accepted length, coordinate or scale (metres): far inside f32
/// range, so that products of a few of them stay finite in parry's f32.
pub const MAX_COORD: f64 = 1e6;

/// Largest output one call allocates (2 GiB); larger batches must be split.
pub const MAX_OUTPUT_BYTES: usize = 2 << 30;

/// Whether every value is finite and at most [`MAX_COORD`] in magnitude.
pub fn in_range(values: &[f64]) -> bool {
    values.iter().all(|x| x.is_finite() && x.abs() <= MAX_COORD)
}

/// [`in_range`], or an error naming `what` and the first value out of range.
pub fn check_coords(what: &str, values: &[f64]) -> Result<()> {
    match values.iter().find(|x| !in_range(&[**x])) {
        Some(x) => Err(Error::Invalid(format!(
            "{what} must be finite with |x| <= {MAX_COORD:e} m, got {x:?}"
        ))),
        None => Ok(()),
    }
}

/// Checks that `rows` items of `row_bytes` each fit in [`MAX_OUTPUT_BYTES`];
/// the error says how to split the batch. `what` names the call, `row` one item.
pub fn check_output(what: &str, rows: usize, row_bytes: usize, row: &str) -> Result<()> {
    let total = rows.saturating_mul(row_bytes);
    if total <= MAX_OUTPUT_BYTES {
        return Ok(());
    }
    let fit = MAX_OUTPUT_BYTES / row_bytes.max(1);
    let advice = if fit == 0 {
        format!("one {row} alone is too large: make it smaller")
    } else {
        let s = if fit == 1 { "" } else { "s" };
        format!("split the batch into calls of at most {fit} {row}{s}")
    };
    Err(Error::Invalid(format!(
        "{what}: the output would take {total} bytes ({rows} {row}s x {row_bytes} bytes), \
         over the limit of {MAX_OUTPUT_BYTES} bytes (2 GiB) per call; {advice}"
    )))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coords_in_f32_safe_range() {
        assert!(check_coords("x", &[0.0, -1e6, 1e6]).is_ok());
        let e = check_coords("box size", &[1.0, 1e39]).unwrap_err();
        assert!(e.to_string().contains("box size") && e.to_string().contains("1e39"));
        assert!(check_coords("x", &[f64::NAN]).is_err());
    }

    #[test]
    fn output_cap_says_how_to_split() {
        assert!(check_output("f", 1000, 1 << 20, "row").is_ok());
        let e = check_output("render_depth", 2, 9 * 8192 * 8192 * 4, "configuration")
            .unwrap_err()
            .to_string();
        assert!(e.contains("one configuration alone is too large"), "{e}");
        let e = check_output("fk", 1 << 30, 24, "configuration")
            .unwrap_err()
            .to_string();
        assert!(e.contains("at most 89478485 configurations"), "{e}");
        // Overflowing products are over the cap, not wrapped.
        assert!(check_output("f", usize::MAX, 3, "row").is_err());
    }
}
