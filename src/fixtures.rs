//! Reading and writing conformance fixtures in the encoding of pilco-matlab's
//! reference files (`tests/fixtures/conformance/README.md`, §2–3): a file holds a
//! `function` name and a list of `cases`; every numeric array is an object
//! `{"shape": [..], "data": nested row-major lists}`.
//!
//! ```
//! use propel::fixtures::{decode_matrix, encode_matrix};
//! let v = serde_json::json!({"shape": [2, 2], "data": [[1, 2], [3, 4]]});
//! let m = decode_matrix(&v).unwrap();
//! assert_eq!(m[(1, 0)], 3.0);
//! assert_eq!(encode_matrix(&m), serde_json::json!({"shape": [2, 2], "data": [[1.0, 2.0], [3.0, 4.0]]}));
//! assert!(decode_matrix(&serde_json::json!({"shape": [2], "data": [1]})).is_err());
//! ```

use crate::error::{Error, Result};
use nalgebra::DMatrix;
use serde_json::{Value, json};
use std::path::Path;

/// A fixture file: the function it exercises and its cases (kept as JSON values,
/// since each function has its own inputs and outputs).
#[derive(Debug, Clone, PartialEq)]
pub struct Fixture {
    /// The `function` field (e.g. `"gp0d"`).
    pub function: String,
    /// The `cases` list.
    pub cases: Vec<Value>,
    /// The optional `tolerance` field: the largest relative error the file allows
    /// for every output (an oracle more exact than double precision sets it; the
    /// comparison's per-function tolerances apply otherwise).
    pub tolerance: Option<f64>,
}

fn load_error(path: &str, reason: impl Into<String>) -> Error {
    Error::Load {
        path: path.to_string(),
        reason: reason.into(),
    }
}

impl Fixture {
    /// Reads and parses a fixture file. Fails with [`Error::Load`] when the file
    /// cannot be read, is not JSON, or lacks `function` or a non-empty `cases` list.
    pub fn read(path: &Path) -> Result<Fixture> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| load_error(&name, e.to_string()))?;
        let value: Value =
            serde_json::from_str(&text).map_err(|e| load_error(&name, e.to_string()))?;
        let function = value
            .get("function")
            .and_then(Value::as_str)
            .ok_or_else(|| load_error(&name, "no \"function\" field"))?
            .to_string();
        let cases = value
            .get("cases")
            .and_then(Value::as_array)
            .filter(|c| !c.is_empty())
            .ok_or_else(|| load_error(&name, "no cases"))?
            .clone();
        let tolerance = match value.get("tolerance") {
            None => None,
            Some(t) => Some(
                t.as_f64()
                    .filter(|t| t.is_finite() && *t > 0.0)
                    .ok_or_else(|| load_error(&name, format!("bad tolerance {t}")))?,
            ),
        };
        Ok(Fixture {
            function,
            cases,
            tolerance,
        })
    }
}

/// `(shape, row-major data)` of an array object.
pub fn decode_array(v: &Value) -> Result<(Vec<usize>, Vec<f64>)> {
    let bad = |why: &str| load_error("array", why);
    let shape: Vec<usize> = v
        .get("shape")
        .and_then(Value::as_array)
        .ok_or_else(|| bad("no shape"))?
        .iter()
        .map(|x| {
            x.as_u64()
                .map(|u| u as usize)
                .ok_or_else(|| bad("bad shape entry"))
        })
        .collect::<Result<_>>()?;
    fn flat(v: &Value, out: &mut Vec<f64>) -> Result<()> {
        match v {
            Value::Array(a) => a.iter().try_for_each(|x| flat(x, out)),
            Value::Number(n) => {
                out.push(
                    n.as_f64()
                        .ok_or_else(|| load_error("array", "bad number"))?,
                );
                Ok(())
            }
            _ => Err(load_error("array", "non-numeric entry")),
        }
    }
    let mut data = Vec::new();
    flat(v.get("data").ok_or_else(|| bad("no data"))?, &mut data)?;
    if data.len() != shape.iter().product::<usize>() {
        return Err(bad(&format!("{} numbers for shape {shape:?}", data.len())));
    }
    Ok((shape, data))
}

/// A 2-D array object as a matrix.
pub fn decode_matrix(v: &Value) -> Result<DMatrix<f64>> {
    let (s, d) = decode_array(v)?;
    if s.len() != 2 {
        return Err(load_error(
            "array",
            format!("expected a 2-D array, got shape {s:?}"),
        ));
    }
    Ok(DMatrix::from_row_slice(s[0], s[1], &d))
}

/// A matrix as an array object (row-major nested lists).
pub fn encode_matrix(m: &DMatrix<f64>) -> Value {
    let rows: Vec<Value> = (0..m.nrows())
        .map(|i| Value::Array((0..m.ncols()).map(|j| json!(m[(i, j)])).collect()))
        .collect();
    json!({"shape": [m.nrows(), m.ncols()], "data": rows})
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read(text: &str) -> Result<Fixture> {
        let path = std::env::temp_dir().join(format!(
            "propel-fixture-{}-{}.json",
            std::process::id(),
            text.len()
        ));
        std::fs::write(&path, text).map_err(|e| load_error("temp", e.to_string()))?;
        let f = Fixture::read(&path);
        let _ = std::fs::remove_file(&path);
        f
    }

    #[test]
    fn a_fixture_may_set_its_own_tolerance() {
        let cases = r#""function": "gp1d", "cases": [{"id": "a"}]"#;
        let plain = read(&format!("{{{cases}}}")).expect("valid");
        assert_eq!(plain.tolerance, None);
        let own = read(&format!("{{{cases}, \"tolerance\": 1e-10}}")).expect("valid");
        assert_eq!(own.tolerance, Some(1e-10));
        for bad in ["-1", "0", "\"tight\""] {
            let r = read(&format!("{{{cases}, \"tolerance\": {bad}}}"));
            assert!(matches!(r, Err(Error::Load { .. })), "{bad}: {r:?}");
        }
    }
}
