//! The committed API specs match the code. `UPDATE_SPECS=1 cargo test --release -p
//! convoy-tests specs` rewrites them.

use convoy::api::openapi::{asyncapi_text, openapi_text};
use convoy_tests::spec_path;

fn check(name: &str, generated: &str) {
    let path = spec_path(name);
    if std::env::var_os("UPDATE_SPECS").is_some() {
        std::fs::create_dir_all(path.parent().expect("api-spec dir")).expect("create api-spec");
        std::fs::write(&path, generated).expect("write spec");
        return;
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        committed == generated,
        "{} is out of date with the code: run `UPDATE_SPECS=1 cargo test --release -p convoy-tests specs` and commit it",
        path.display()
    );
}

#[test]
fn openapi_spec_matches_code() {
    check("openapi.yaml", &openapi_text());
}

#[test]
fn asyncapi_spec_matches_code() {
    check("asyncapi.yaml", &asyncapi_text());
}

#[test]
fn every_openapi_response_has_a_description() {
    let doc = convoy::api::openapi::openapi_json();
    let paths = doc["paths"].as_object().expect("paths");
    assert!(paths.len() >= 15, "only {} paths", paths.len());
    for (path, item) in paths {
        for (method, op) in item.as_object().expect("path item") {
            let responses = op["responses"].as_object().expect("responses");
            assert!(!responses.is_empty(), "{method} {path} has no responses");
            for (status, r) in responses {
                let d = r["description"].as_str().unwrap_or("");
                assert!(!d.is_empty(), "{method} {path} {status} has no description");
            }
        }
    }
}
