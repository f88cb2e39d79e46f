//! `convoy plan` end to end: the real binary on the shipped maps.

use std::path::PathBuf;
use std::process::{Command, Output};

fn maps() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../maps")
}

fn convoy(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_convoy"))
        .arg("plan")
        .args(args)
        .output()
        .expect("run convoy")
}

fn map(name: &str) -> String {
    maps().join(name).to_string_lossy().into_owned()
}

fn stderr_line(out: &Output) -> String {
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(err.lines().count(), 1, "stderr is not one line: {err:?}");
    err
}

#[test]
fn plans_the_worked_example() {
    let out = convoy(&[
        "--map",
        &map("thesis-5x5.map"),
        "--from",
        "0,0",
        "--to",
        "4,4",
    ]);
    assert_eq!(out.status.code(), Some(0));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("cost: 8\n"), "{text}");
    assert!(
        text.contains("cells (9): (0,0) (0,1) (1,1) (2,1)"),
        "{text}"
    );
    assert!(text.contains("waypoints ("), "{text}");
}

#[test]
fn json_output_has_cells_waypoints_and_cost() {
    let out = convoy(&[
        "--map",
        &map("nav-8x15.map"),
        "--from",
        "1,1",
        "--to",
        "13,1",
        "--json",
        "--trim",
        "0.2",
    ]);
    assert_eq!(out.status.code(), Some(0));
    let doc: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(doc["cost"], 18.0);
    assert_eq!(doc["cells"].as_array().unwrap().len(), 19);
    assert_eq!(doc["cells"][0], serde_json::json!({"x": 1, "y": 1}));
    // The thesis's start (1, 6) m is the first waypoint on the 1 m nav map.
    assert_eq!(doc["waypoints"][0], serde_json::json!({"x": 1.0, "y": 6.0}));
    assert_eq!(doc["trim_m"], 0.2);
}

#[test]
fn bad_input_exits_2_with_one_line() {
    let m = map("thesis-5x5.map");
    let blocked = convoy(&["--map", &m, "--from", "1,0", "--to", "4,4"]);
    assert_eq!(blocked.status.code(), Some(2));
    assert!(stderr_line(&blocked).contains("start cell (1, 0) is blocked"));
    let outside = convoy(&["--map", &m, "--from", "0,0", "--to", "4,5"]);
    assert_eq!(outside.status.code(), Some(2));
    assert!(stderr_line(&outside).contains("outside the 5x5 map"));
    let garbled = convoy(&["--map", &m, "--from", "0;0", "--to", "4,4"]);
    assert_eq!(garbled.status.code(), Some(2));
    assert!(stderr_line(&garbled).contains("column,row"));
    let conn = convoy(&[
        "--map",
        &m,
        "--from",
        "0,0",
        "--to",
        "4,4",
        "--connectivity",
        "6",
    ]);
    assert_eq!(conn.status.code(), Some(2));
    stderr_line(&conn);

    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.map");
    std::fs::write(&bad, "type octile\nheight 2\nwidth 2\nmap\n..\n.x\n").unwrap();
    let malformed = convoy(&[
        "--map",
        bad.to_str().unwrap(),
        "--from",
        "0,0",
        "--to",
        "1,0",
    ]);
    assert_eq!(malformed.status.code(), Some(2));
    assert!(stderr_line(&malformed).contains("bad.map: line 6, column 2"));
}

#[test]
fn stations_name_the_same_cells_as_their_coordinates() {
    let m = map("env1.map");
    let named = convoy(&["--map", &m, "--from", "start", "--to", "goal", "--json"]);
    let cells = convoy(&["--map", &m, "--from", "0,2", "--to", "10,5", "--json"]);
    assert_eq!(named.status.code(), Some(0), "{named:?}");
    assert_eq!(cells.status.code(), Some(0), "{cells:?}");
    let named: serde_json::Value = serde_json::from_slice(&named.stdout).unwrap();
    let cells: serde_json::Value = serde_json::from_slice(&cells.stdout).unwrap();
    assert_eq!(named, cells);
    assert_eq!(named["from"], serde_json::json!({"x": 0, "y": 2}));

    let unknown = convoy(&["--map", &m, "--from", "dock-z", "--to", "goal"]);
    assert_eq!(unknown.status.code(), Some(2));
    let line = stderr_line(&unknown);
    assert!(line.contains("`dock-z`"), "{line}");
    assert!(line.contains("goal, park-1, park-2"), "{line}");
}

#[test]
fn no_path_exits_1_and_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let walled = dir.path().join("walled.map");
    std::fs::write(&walled, "type octile\nheight 1\nwidth 3\nmap\n.@.\n").unwrap();
    let out = convoy(&[
        "--map",
        walled.to_str().unwrap(),
        "--from",
        "0,0",
        "--to",
        "2,0",
    ]);
    assert_eq!(out.status.code(), Some(1));
    assert!(stderr_line(&out).contains("no path from (0, 0) to (2, 0)"));
}

#[test]
fn scen_mode_prints_one_line_per_query_and_a_summary() {
    let dir = tempfile::tempdir().unwrap();
    let scen = dir.path().join("q.scen");
    // Two queries on the 5x5 example: A -> Y (8), and D -> A (5: D I H G F A).
    std::fs::write(
        &scen,
        "version 1\n0\tthesis-5x5.map\t5\t5\t0\t0\t4\t4\t8\n0\tthesis-5x5.map\t5\t5\t3\t0\t0\t0\t5\n",
    )
    .unwrap();
    let m = map("thesis-5x5.map");
    let out = convoy(&["--map", &m, "--scen", scen.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(0));
    let lines: Vec<serde_json::Value> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 3);
    assert_eq!(
        lines[0],
        serde_json::json!({"index": 0, "cost": 8.0, "cells": 9})
    );
    assert_eq!(
        lines[1],
        serde_json::json!({"index": 1, "cost": 5.0, "cells": 6})
    );
    assert_eq!(lines[2]["summary"], true);
    assert_eq!(lines[2]["queries"], 2);
    assert_eq!(lines[2]["no_path"], 0);
    assert_eq!(lines[2]["total_cost"], 13.0);
    assert!(lines[2]["median_us"].as_f64().unwrap() > 0.0);

    // Reserved in file order: A -> Y takes F, G, H, so D -> A is cut off.
    let out = convoy(&["--map", &m, "--scen", scen.to_str().unwrap(), "--reserve"]);
    assert_eq!(out.status.code(), Some(0));
    let text = String::from_utf8_lossy(&out.stdout);
    let second: serde_json::Value = serde_json::from_str(text.lines().nth(1).unwrap()).unwrap();
    assert_eq!(
        second,
        serde_json::json!({"index": 1, "cost": null, "cells": 0})
    );
    assert!(text.contains(r#""no_path":1"#), "{text}");
}

#[test]
fn scen_mode_plans_the_benchmark_file() {
    let out = convoy(&[
        "--map",
        &map("warehouse-161x63.map"),
        "--scen",
        &map("warehouse-161x63.scen"),
    ]);
    assert_eq!(out.status.code(), Some(0));
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(text.lines().count(), 201);
    let summary: serde_json::Value = serde_json::from_str(text.lines().last().unwrap()).unwrap();
    assert_eq!(summary["queries"], 200);
    assert_eq!(summary["no_path"], 0);
    // The file's optimal lengths sum to the same total.
    let scen = std::fs::read_to_string(maps().join("warehouse-161x63.scen")).unwrap();
    let want: f64 = scen
        .lines()
        .skip(1)
        .map(|l| l.split('\t').nth(8).unwrap().parse::<f64>().unwrap())
        .sum();
    assert_eq!(summary["total_cost"].as_f64().unwrap(), want);
}

#[test]
fn scen_with_bad_query_exits_2() {
    let dir = tempfile::tempdir().unwrap();
    let scen = dir.path().join("bad.scen");
    std::fs::write(&scen, "version 1\n0\tm\t5\t5\t1\t0\t4\t4\t8\n").unwrap();
    let out = convoy(&[
        "--map",
        &map("thesis-5x5.map"),
        "--scen",
        scen.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = stderr_line(&out);
    assert!(err.contains("line 2") && err.contains("blocked"), "{err}");
    let wrong = dir.path().join("wrong.scen");
    std::fs::write(&wrong, "version 1\n0\tm\t6\t5\t0\t0\t4\t4\t8\n").unwrap();
    let out = convoy(&[
        "--map",
        &map("thesis-5x5.map"),
        "--scen",
        wrong.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr_line(&out).contains("6x5"));
}
