//! How long validation takes on large graphs (run with `--release`):
//! `cargo run --release -p graspgraph-scene-graph --example validate_speed`.
//!
//! Prints the seconds `SceneGraph::from_json_str` takes on 100,000-node graphs of several
//! shapes, valid and invalid, beside the seconds plain `serde_json` takes to parse the text.

use std::time::Instant;

use serde_json::{Map, Value, json};

fn node(contains: Vec<String>) -> Value {
    json!({"affordance": ["pickable"], "contains": contains,
           "position_in_cartesian_space": "x", "things_to_know": "x", "coordinates": [0.1, 0.2, 0.3]})
}

fn document(nodes: Vec<(String, Value)>) -> String {
    Value::Object(nodes.into_iter().collect::<Map<String, Value>>()).to_string()
}

fn main() {
    let n = 100_000;
    let names: Vec<String> = (0..n).map(|k| format!("object_{k}")).collect();
    let flat = {
        let mut nodes = vec![
            ("workspace".to_owned(), node(vec!["table".into()])),
            ("table".to_owned(), node(names.clone())),
        ];
        nodes.extend(names.iter().map(|name| (name.clone(), node(vec![]))));
        document(nodes)
    };
    let chain = {
        let mut nodes = vec![("workspace".to_owned(), node(vec![names[0].clone()]))];
        for k in 0..n {
            let inner = names.get(k + 1).cloned().into_iter().collect();
            nodes.push((names[k].clone(), node(inner)));
        }
        document(nodes)
    };
    let unknown = {
        let ghosts: Vec<String> = (0..n).map(|k| format!("ghost_{k}")).collect();
        let mut nodes = vec![
            ("workspace".to_owned(), node(vec!["table".into()])),
            ("table".to_owned(), node(ghosts)),
        ];
        nodes.extend(names.iter().map(|name| (name.clone(), node(vec![]))));
        document(nodes)
    };
    let cycle = {
        let mut nodes = vec![("workspace".to_owned(), node(vec![]))];
        for k in 0..n {
            nodes.push((names[k].clone(), node(vec![names[(k + 1) % n].clone()])));
        }
        document(nodes)
    };
    for (label, text, valid) in [
        ("flat: 100k nodes on the table", &flat, true),
        ("chain: 100k nodes deep", &chain, true),
        ("100k unknown contains entries", &unknown, false),
        ("one 100k-node containment cycle", &cycle, false),
    ] {
        let started = Instant::now();
        let parsed: Value = serde_json::from_str(text).expect("JSON");
        let parse_secs = started.elapsed().as_secs_f64();
        drop(parsed);
        let started = Instant::now();
        let result = graspgraph_scene_graph::SceneGraph::from_json_str(text);
        let secs = started.elapsed().as_secs_f64();
        assert_eq!(result.is_ok(), valid, "{label}");
        println!(
            "{label}: {secs:.3} s ({} MB; parsing the JSON alone takes {parse_secs:.3} s)",
            text.len() / 1_000_000
        );
    }
}
