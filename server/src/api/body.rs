//! The JSON request body extractor of every endpoint that takes one.
//!
//! JSON has one number type, and the OpenAPI document's `integer` (JSON Schema's) includes
//! `1.0`: a client that writes every number as a float (JavaScript's `JSON.stringify` of a
//! computed value, Python's `float`) sends valid data. serde refuses `1.0` for an integer
//! field, so [`JsonBody`] reads the body as a JSON value first (content type, size limit,
//! syntax and read timeout as axum's `Json` checks them), turns every float with an exact
//! integer value into that integer, and only then deserializes the request type. A float
//! with a fraction (`1.5`) is still refused where an integer is expected.

use crate::api::error::ApiError;
use axum::Json;
use axum::extract::{FromRequest, Request};
use axum::http::StatusCode;
use serde::de::DeserializeOwned;
use serde_json::{Number, Value};

/// A request body of type `T`, read as described in the module documentation. A body that
/// is not JSON is refused as by axum's `Json` (400 `invalid_json`, 413, 415); one whose
/// values do not fit `T` with 422 `invalid_body`: `invalid request body: FIELD: WHAT`.
#[derive(Debug, Clone, PartialEq)]
pub struct JsonBody<T>(pub T);

impl<T, S> FromRequest<S> for JsonBody<T>
where
    T: DeserializeOwned,
    S: Send + Sync,
{
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &S) -> Result<Self, Self::Rejection> {
        let Json(mut value) = Json::<Value>::from_request(req, state).await?;
        integral_floats_to_integers(&mut value);
        serde_path_to_error::deserialize(value)
            .map(JsonBody)
            .map_err(|e| {
                let path = e.path().to_string();
                let what = crate::api::error::in_user_words(&e.into_inner().to_string());
                let message = if path == "." {
                    format!("invalid request body: {what}")
                } else {
                    format!("invalid request body: {path}: {what}")
                };
                ApiError::new(StatusCode::UNPROCESSABLE_ENTITY, "invalid_body", message)
            })
    }
}

/// Replaces, everywhere in `value`, a float whose value is an integer that `i64` or `u64`
/// holds exactly (`1.0`, `-3.0`, `1e3`) by that integer. Other numbers are left alone.
pub fn integral_floats_to_integers(value: &mut Value) {
    match value {
        Value::Number(n) => {
            if let Some(i) = integral(n) {
                *n = i;
            }
        }
        Value::Array(items) => items.iter_mut().for_each(integral_floats_to_integers),
        Value::Object(fields) => fields.values_mut().for_each(integral_floats_to_integers),
        Value::Null | Value::Bool(_) | Value::String(_) => {}
    }
}

/// The integer equal to `n`, if `n` is a float with an integer value in `i64` or `u64`.
fn integral(n: &Number) -> Option<Number> {
    if !n.is_f64() {
        return None;
    }
    let f = n.as_f64()?;
    if !f.is_finite() || f.fract() != 0.0 {
        return None;
    }
    // 2^63 and 2^64 are exact as f64; the casts below are exact inside these bounds.
    const TWO_63: f64 = 9_223_372_036_854_775_808.0;
    const TWO_64: f64 = 18_446_744_073_709_551_616.0;
    if (-TWO_63..TWO_63).contains(&f) {
        Some(Number::from(f as i64))
    } else if (0.0..TWO_64).contains(&f) {
        Some(Number::from(f as u64))
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn integral_floats_become_integers_and_the_rest_is_unchanged() {
        let mut v: Value = serde_json::from_str(
            r#"{"a": 1.0, "b": [2.0, -3.0, 1e3, 1.5, 7], "c": {"d": 1e300, "e": 5e-324},
                "f": "1.0", "g": 1.8446744073709552e19, "h": -0.0}"#,
        )
        .unwrap();
        integral_floats_to_integers(&mut v);
        assert_eq!(v["a"], json!(1));
        assert!(v["a"].is_i64());
        assert_eq!(v["b"], json!([2, -3, 1000, 1.5, 7]));
        assert!(v["c"]["d"].is_f64(), "beyond u64: left a float");
        assert!(v["c"]["e"].is_f64());
        assert_eq!(v["f"], json!("1.0"));
        assert!(v["g"].is_f64(), "2^64 itself does not fit u64");
        assert_eq!(v["h"], json!(0));
    }

    #[test]
    fn integer_fields_take_integral_floats_and_refuse_fractions() {
        #[derive(serde::Deserialize, Debug)]
        struct Req {
            #[allow(dead_code)]
            cell: [u32; 2],
        }
        let mut ok = json!({"cell": [1.0, 2.0]});
        integral_floats_to_integers(&mut ok);
        assert!(serde_path_to_error::deserialize::<_, Req>(ok).is_ok());
        let mut bad = json!({"cell": [1.5, 2.0]});
        integral_floats_to_integers(&mut bad);
        let e = serde_path_to_error::deserialize::<_, Req>(bad).unwrap_err();
        assert_eq!(e.path().to_string(), "cell[0]");
    }
}
