//! `POST /routes/preview`: a dry-run plan that reserves nothing and takes no route id; the
//! OpenAPI document the server serves states the limits forms check before submitting.

use convoy_tests::{TestServer, sim_config};
use serde_json::json;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_preview_reserves_nothing_and_plans_what_a_reservation_would() -> anyhow::Result<()> {
    let s = TestServer::start(sim_config()).await?;
    let (st, first) = s
        .post("/routes", &json!({"start": [6, 0], "goal": [6, 2]}))
        .await?;
    assert_eq!(st, 201, "{first}");
    let (_, routes_before) = s.get("/routes").await?;

    let ask = json!({"start": [8, 3], "goal": [10, 5]});
    let (st, preview) = s.post("/routes/preview", &ask).await?;
    assert_eq!(st, 200, "{preview}");
    assert!(
        preview.get("id").is_none(),
        "a preview has no route id: {preview}"
    );
    assert_eq!(preview["start"], json!([8, 3]));
    assert_eq!(preview["goal"], json!([10, 5]));
    let cells = preview["cells"].as_array().cloned().unwrap_or_default();
    assert!(cells.len() >= 5, "{preview}");
    assert!(!preview["waypoints_m"].as_array().is_none_or(Vec::is_empty));
    // A second preview of the same cells plans the same: nothing was reserved by the first.
    let (st, again) = s.post("/routes/preview", &ask).await?;
    assert_eq!((st, &again), (200, &preview));
    let (_, routes_after) = s.get("/routes").await?;
    assert_eq!(routes_after, routes_before, "GET /routes after previews");

    // The reservation plans the same route, free to take, with the next id.
    let (st, reserved) = s.post("/routes", &ask).await?;
    assert_eq!(st, 201, "{reserved}");
    assert_eq!(reserved["cells"], preview["cells"]);
    assert_eq!(
        reserved["id"].as_u64(),
        first["id"].as_u64().map(|i| i + 1),
        "previews take no route id"
    );
    // Reserved cells are obstacles for a preview as for a reservation.
    let (st, b) = s.post("/routes/preview", &ask).await?;
    assert_eq!(st, 409, "{b}");
    let (st, b) = s
        .post(
            "/routes/preview",
            &json!({"start": [0, 0], "goal": [9999, 0]}),
        )
        .await?;
    assert_eq!(st, 422, "{b}");
    s.server.shutdown().await;
    Ok(())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_served_openapi_document_states_the_task_offset_range() -> anyhow::Result<()> {
    let s = TestServer::start(sim_config()).await?;
    let (st, doc) = s.get("/openapi.json").await?;
    assert_eq!(st, 200);
    let offset = &doc["components"]["schemas"]["TaskSpec"]["properties"]["offset_m"];
    assert_eq!(
        (offset["minimum"].as_f64(), offset["maximum"].as_f64()),
        (Some(0.15), Some(2.0)),
        "{offset}"
    );
    assert!(doc["paths"]["/api/v1/routes/preview"]["post"].is_object());
    assert!(doc["paths"]["/api/v1/events"]["get"].is_object());
    s.server.shutdown().await;
    Ok(())
}
