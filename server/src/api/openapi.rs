//! The OpenAPI document, generated from the handlers' and types' annotations (utoipa), and
//! the JSON schemas of the WebSocket messages for `api-spec/asyncapi.yaml`.
//!
//! [`ApiDoc`] holds what no handler says (title, tags, the WebSocket messages' schemas); the
//! paths come from the route registry ([`endpoints`]), the same table the router is built
//! from.

use crate::api::error::ErrorBody;
use crate::api::tasks::Pruned;
use crate::api::telemetry::{LaggedStream, WsMessage};
use crate::api::{API_PREFIX, endpoints};
use crate::app::faults::{FaultAck, FaultRequest};
use crate::app::{EstopStatus, LoggedEvent, ResumeAll};
use crate::fleet::guard::SafetyCounters;
use crate::fleet::model::*;
use crate::fleet::runs::{RobotRms, RunSummary};
use crate::fleet::tasks::TaskView;
use crate::fleet::telemetry::*;
use crate::task::{
    PauseCause, Phase, Place, Progress, RobotChoice, TaskSpec, TaskState, TaskTimes, WaitReason,
};
use utoipa::OpenApi;

/// The document's frame: info, tags and the schemas no handler names (the WebSocket
/// messages); [`openapi`] adds the registry's paths.
#[derive(OpenApi)]
#[openapi(
    info(
        title = "Convoy fleet server API",
        description = "REST/JSON API of the Convoy fleet-control server (prefix /api/v1). \
            Errors are JSON `{\"error\": code, \"message\": text}`. The telemetry WebSocket \
            (`GET /api/v1/telemetry`) is described in asyncapi.yaml.",
        license(name = "MIT"),
    ),
    components(schemas(
        ErrorBody, Health, EstopStatus, ResumeAll, MapView, ShippedMap, RouteRequest, RouteView,
        ConnectivityParam, HeuristicParam, RobotView, FormationRequest, FormationView,
        MemberRequest, MemberView, Gains, Coupling, Tolerances, Topology, Direction,
        Snapshot, TelemetryFrame, RobotTelemetry, FormationProgress, FormationState, Event,
        EventKind, PoseView, ErrorView, WheelsView, LinkStateView, WsMessage, LaggedStream,
        SafetyCounters, FaultRequest, FaultAck,
        TaskSpec, TaskView, Place, RobotChoice, TaskState, PauseCause, Progress, Phase,
        TaskTimes, WaitReason, RunSummary, RobotRms, LoggedEvent, Pruned,
    )),
    tags(
        (name = "system", description = "Health and emergency stop"),
        (name = "map", description = "The warehouse map"),
        (name = "routes", description = "Reserved routes (A* with reservations, trimmed corners)"),
        (name = "robots", description = "Robot state"),
        (name = "formations", description = "Formations driving reserved routes"),
        (name = "telemetry", description = "WebSocket telemetry and the event log"),
        (name = "sim", description = "Fault injection (simulated mode only)"),
        (name = "camera", description = "WebSocket camera view: overlaid JPEG frames"),
        (name = "tasks", description = "Delivery tasks: queue, formation, reserved routes, return trip"),
        (name = "runs", description = "Recorded formation runs: summaries, CSV signals, PNG plots"),
    )
)]
pub struct ApiDoc;

/// The REST API's OpenAPI 3.1 document: [`ApiDoc`] with every registered endpoint under
/// [`API_PREFIX`].
pub fn openapi() -> utoipa::openapi::OpenApi {
    let doc = ApiDoc::openapi().nest(API_PREFIX, endpoints().into_openapi());
    constrained(doc)
}

/// What the server checks beyond the Rust types, as far as a schema can say it: fixed-size
/// arrays (`[T; 2]` fields), non-empty lists, positive gains and sizes, the task offset's
/// range, the map's size bound (the default `[limits]`), and variants that refuse unknown
/// fields. `(schema, path inside it, keywords merged in)`.
const CONSTRAINTS: &[(&str, &[&str], &str)] = &[
    (
        "FormationRequest",
        &["properties", "links", "items"],
        r#"{"minItems": 2, "maxItems": 2}"#,
    ),
    (
        "FormationRequest",
        &["properties", "members"],
        r#"{"minItems": 1}"#,
    ),
    (
        "MapView",
        &["properties", "origin_m"],
        r#"{"minItems": 2, "maxItems": 2}"#,
    ),
    (
        "MapView",
        &["properties", "cell_size_m"],
        r#"{"exclusiveMinimum": 0}"#,
    ),
    (
        "MapView",
        &["properties", "width"],
        r#"{"minimum": 1, "maximum": 1024}"#,
    ),
    (
        "MapView",
        &["properties", "height"],
        r#"{"minimum": 1, "maximum": 1024}"#,
    ),
    (
        "MapView",
        &["properties", "rows"],
        r#"{"minItems": 1, "maxItems": 1024}"#,
    ),
    (
        "TaskSpec",
        &["properties", "offset_m"],
        r#"{"minimum": 0.15, "maximum": 2}"#,
    ),
    (
        "Place",
        &["oneOf", "0"],
        r#"{"minItems": 2, "maxItems": 2}"#,
    ),
    (
        "RobotChoice",
        &["oneOf", "0"],
        r#"{"minItems": 1, "uniqueItems": true}"#,
    ),
    ("RobotChoice", &["oneOf", "1"], r#"{"minimum": 1}"#),
    (
        "Coupling",
        &["properties", "c_x"],
        r#"{"exclusiveMinimum": 0}"#,
    ),
    (
        "Coupling",
        &["properties", "c_y"],
        r#"{"exclusiveMinimum": 0}"#,
    ),
    (
        "Gains",
        &["properties", "k_x"],
        r#"{"exclusiveMinimum": 0}"#,
    ),
    (
        "Gains",
        &["properties", "k_y"],
        r#"{"exclusiveMinimum": 0}"#,
    ),
    (
        "Gains",
        &["properties", "k_theta"],
        r#"{"exclusiveMinimum": 0}"#,
    ),
    (
        "Tolerances",
        &["properties", "xy_m"],
        r#"{"exclusiveMinimum": 0}"#,
    ),
    (
        "Tolerances",
        &["properties", "theta_m"],
        r#"{"exclusiveMinimum": 0}"#,
    ),
];

fn constrained(doc: utoipa::openapi::OpenApi) -> utoipa::openapi::OpenApi {
    let Ok(mut v) = serde_json::to_value(&doc) else {
        return doc;
    };
    let schemas = &mut v["components"]["schemas"];
    for (schema, path, keywords) in CONSTRAINTS {
        let mut at = &mut schemas[*schema];
        for step in *path {
            at = match step.parse::<usize>() {
                Ok(i) => &mut at[i],
                Err(_) => &mut at[*step],
            };
        }
        if let (Some(obj), Ok(serde_json::Value::Object(add))) =
            (at.as_object_mut(), serde_json::from_str(keywords))
        {
            obj.extend(add);
        }
    }
    // Fault variants with fields refuse fields they do not name (`clear`, a unit variant,
    // ignores them).
    if let Some(variants) = schemas["FaultRequest"]["oneOf"].as_array_mut() {
        for variant in variants {
            let fields = variant["properties"].as_object().map_or(0, |p| p.len());
            if let Some(obj) = variant.as_object_mut().filter(|_| fields > 1) {
                obj.insert(
                    "additionalProperties".into(),
                    serde_json::Value::Bool(false),
                );
            }
        }
    }
    serde_json::from_value(v).unwrap_or(doc)
}

/// The OpenAPI document as YAML (committed as `api-spec/openapi.yaml`).
pub fn openapi_text() -> String {
    openapi()
        .to_yaml()
        .unwrap_or_else(|e| format!("error: {e}\n"))
}

/// The OpenAPI document as a JSON value (for validators).
pub fn openapi_json() -> serde_json::Value {
    serde_json::to_value(openapi()).unwrap_or_default()
}

/// The AsyncAPI 3.0 document of the telemetry WebSocket as YAML (committed as
/// `api-spec/asyncapi.yaml`).
pub fn asyncapi_text() -> String {
    yaml_serde::to_string(&asyncapi_json()).unwrap_or_else(|e| format!("error: {e}\n"))
}

/// The AsyncAPI 3.0 document of the telemetry WebSocket; message schemas are the same
/// generated schemas as in the OpenAPI document.
pub fn asyncapi_json() -> serde_json::Value {
    let openapi = openapi();
    let schemas = openapi
        .components
        .as_ref()
        .map(|c| serde_json::to_value(&c.schemas).unwrap_or_default())
        .unwrap_or_default();
    // AsyncAPI references components by `#/components/schemas/...`, as OpenAPI does.
    let doc = serde_json::json!({
        "asyncapi": "3.0.0",
        "info": {
            "title": "Convoy telemetry WebSocket",
            "version": env!("CARGO_PKG_VERSION"),
            "description": "Server-to-client messages on GET /api/v1/telemetry. The first message \
                of every connection is a `snapshot`; then `telemetry` at the configured rate \
                (default 10 Hz), `event` messages as they happen, and `lagged` when the client \
                was too slow and frames or events were skipped. Clients send nothing."
        },
        "servers": {
            "local": { "host": "127.0.0.1:8080", "protocol": "ws", "pathname": "/api/v1/telemetry" }
        },
        "channels": {
            "telemetry": {
                "address": "/api/v1/telemetry",
                "messages": {
                    "snapshot": { "$ref": "#/components/messages/snapshot" },
                    "telemetry": { "$ref": "#/components/messages/telemetry" },
                    "event": { "$ref": "#/components/messages/event" },
                    "lagged": { "$ref": "#/components/messages/lagged" }
                }
            }
        },
        "operations": {
            "receiveTelemetry": {
                "action": "send",
                "channel": { "$ref": "#/channels/telemetry" },
                "summary": "The server sends these messages to every connected client.",
                "messages": [
                    { "$ref": "#/channels/telemetry/messages/snapshot" },
                    { "$ref": "#/channels/telemetry/messages/telemetry" },
                    { "$ref": "#/channels/telemetry/messages/event" },
                    { "$ref": "#/channels/telemetry/messages/lagged" }
                ]
            }
        },
        "components": {
            "messages": {
                "snapshot": { "name": "snapshot", "summary": "Full state on connect (type = snapshot)", "payload": { "$ref": "#/components/schemas/WsMessage" } },
                "telemetry": { "name": "telemetry", "summary": "Periodic per-robot pose, v, ω, errors, wheel speeds, pose age and formation progress (type = telemetry)", "payload": { "$ref": "#/components/schemas/WsMessage" } },
                "event": { "name": "event", "summary": "Discrete event: started, waypoint reached, completed, fault … (type = event)", "payload": { "$ref": "#/components/schemas/WsMessage" } },
                "lagged": { "name": "lagged", "summary": "Frames or events skipped for a slow client (type = lagged)", "payload": { "$ref": "#/components/schemas/WsMessage" } }
            },
            "schemas": schemas
        }
    });
    doc
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_path_comes_from_the_registry() {
        assert!(
            ApiDoc::openapi().paths.paths.is_empty(),
            "ApiDoc lists paths of its own: register handlers in api::endpoints instead"
        );
        let registered = endpoints().into_openapi().paths.paths.len();
        assert_eq!(openapi().paths.paths.len(), registered);
    }

    #[test]
    fn the_events_kind_pattern_names_exactly_the_event_kinds() {
        let doc = openapi_json();
        let params = doc["paths"]["/api/v1/events"]["get"]["parameters"]
            .as_array()
            .cloned()
            .unwrap_or_default();
        let kind = params
            .iter()
            .find(|p| p["name"] == "kind")
            .expect("kind parameter");
        let pattern = kind["schema"]["pattern"].as_str().expect("a pattern");
        // The alternation appears twice (first kind, then each after a comma).
        let alternation = format!("({})", crate::app::EVENT_KINDS.join("|"));
        assert_eq!(pattern.matches(&alternation).count(), 2, "{pattern}");
    }
}
