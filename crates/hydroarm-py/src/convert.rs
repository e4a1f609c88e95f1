//! Reading numbers from Python objects, with errors that name the argument.
//!
//! Every binding that takes an array goes through [`read_array_into`] (or its
//! shorthands [`read_vector`] and [`read_vector_into`]): any array-like that
//! numpy converts to float64 (a float64 array without a copy, other dtypes,
//! lists, tuples) is accepted, its shape is checked exactly and every element
//! must be finite. Failures raise `ValueError` (or `TypeError` when numpy
//! cannot convert the object at all) with messages like
//!
//! ```text
//! state must have shape (4,), got shape (2, 2)
//! state must be finite, got state[1] = nan
//! dt must be finite and > 0, got -0.001
//! ```

use numpy::{AllowTypeChange, PyArrayLikeDyn, PyUntypedArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;

/// Formats a shape as Python prints a tuple: `()`, `(4,)`, `(2, 2)`.
pub fn shape_repr(shape: &[usize]) -> String {
    match shape {
        [n] => format!("({n},)"),
        _ => {
            let dims: Vec<String> = shape.iter().map(usize::to_string).collect();
            format!("({})", dims.join(", "))
        }
    }
}

/// Formats a flat index into `shape` as `name[i]` or `name[i, j]`.
fn element_name(name: &str, shape: &[usize], flat: usize) -> String {
    let mut index = vec![0; shape.len()];
    let mut rest = flat;
    for (slot, &dim) in index.iter_mut().zip(shape).rev() {
        *slot = rest % dim.max(1);
        rest /= dim.max(1);
    }
    let index: Vec<String> = index.iter().map(usize::to_string).collect();
    format!("{name}[{}]", index.join(", "))
}

/// Converts `obj` to a read-only float64 numpy array of any shape.
///
/// A float64 array is borrowed as it is; anything else goes through numpy's
/// conversion. An object numpy cannot convert raises `TypeError` or
/// `ValueError` (numpy's own class) naming `name`, with numpy's error as cause.
pub fn as_f64_array<'py>(
    obj: &Bound<'py, PyAny>,
    name: &str,
) -> PyResult<PyArrayLikeDyn<'py, f64, AllowTypeChange>> {
    obj.extract::<PyArrayLikeDyn<'py, f64, AllowTypeChange>>()
        .map_err(|cause| {
            let py = obj.py();
            let type_name = obj
                .get_type()
                .name()
                .map_or_else(|_| "?".to_owned(), |n| n.to_string());
            let message =
                format!("{name} must be an array-like of numbers, got a {type_name}: {cause}");
            let err = if cause.is_instance_of::<PyTypeError>(py) {
                PyTypeError::new_err(message)
            } else {
                PyValueError::new_err(message)
            };
            err.set_cause(py, Some(cause));
            err
        })
}

/// Raises `ValueError` unless `got == expected`.
pub fn check_shape(name: &str, got: &[usize], expected: &[usize]) -> PyResult<()> {
    if got == expected {
        Ok(())
    } else {
        Err(PyValueError::new_err(format!(
            "{name} must have shape {}, got shape {}",
            shape_repr(expected),
            shape_repr(got)
        )))
    }
}

/// Raises `ValueError` naming the first non-finite element of `values`,
/// laid out in C order with `shape`.
pub fn check_finite(name: &str, values: &[f64], shape: &[usize]) -> PyResult<()> {
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(flat) => Err(PyValueError::new_err(format!(
            "{name} must be finite, got {} = {}",
            element_name(name, shape, flat),
            py_float(values[flat])
        ))),
    }
}

/// Raises `ValueError` unless `value` is finite and strictly positive.
pub fn check_positive(name: &str, value: f64) -> PyResult<f64> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(PyValueError::new_err(format!(
            "{name} must be finite and > 0, got {}",
            py_float(value)
        )))
    }
}

/// Reads an array of exactly `shape` from `obj` into `out` (C order), which
/// must hold `shape.iter().product()` elements. Allocates nothing when `obj`
/// is already a float64 array.
pub fn read_array_into(
    obj: &Bound<'_, PyAny>,
    name: &str,
    shape: &[usize],
    out: &mut [f64],
) -> PyResult<()> {
    debug_assert_eq!(out.len(), shape.iter().product::<usize>());
    let array = as_f64_array(obj, name)?;
    check_shape(name, array.shape(), shape)?;
    for (slot, value) in out.iter_mut().zip(array.as_array().iter()) {
        *slot = *value;
    }
    check_finite(name, out, shape)
}

/// Reads a vector of length `out.len()` from `obj` into `out`.
pub fn read_vector_into(obj: &Bound<'_, PyAny>, name: &str, out: &mut [f64]) -> PyResult<()> {
    let n = out.len();
    read_array_into(obj, name, &[n], out)
}

/// Reads a vector of length `N` from `obj`.
pub fn read_vector<const N: usize>(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<[f64; N]> {
    let mut out = [0.0; N];
    read_vector_into(obj, name, &mut out)?;
    Ok(out)
}

/// `v` as Python's `repr(float)` prints the values that appear in messages
/// (`nan`, `inf`, `-inf`, `0.5`, `3.0`); finite values use Rust's shortest
/// round-trip form.
pub fn py_float(v: f64) -> String {
    if v.is_nan() {
        "nan".to_owned()
    } else if v.is_infinite() {
        if v > 0.0 { "inf" } else { "-inf" }.to_owned()
    } else {
        format!("{v:?}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shapes_print_like_python_tuples() {
        assert_eq!(shape_repr(&[]), "()");
        assert_eq!(shape_repr(&[4]), "(4,)");
        assert_eq!(shape_repr(&[2, 3]), "(2, 3)");
    }

    #[test]
    fn element_names_unravel_c_order() {
        assert_eq!(element_name("x", &[4], 2), "x[2]");
        assert_eq!(element_name("m", &[2, 3], 4), "m[1, 1]");
        assert_eq!(element_name("m", &[2, 3], 5), "m[1, 2]");
    }

    #[test]
    fn floats_print_like_python() {
        assert_eq!(py_float(f64::NAN), "nan");
        assert_eq!(py_float(f64::NEG_INFINITY), "-inf");
        assert_eq!(py_float(3.0), "3.0");
        assert_eq!(py_float(-0.001), "-0.001");
    }
}
