//! The shipped Foxglove layout (`config/foxglove/touchplan.json`) names only topics the view
//! advertises (and fields their messages have), so it does not go stale when a topic is
//! renamed.

use serde_json::Value;
use touchplan_view::channels::ChannelTable;

fn layout() -> Value {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config/foxglove/touchplan.json"
    );
    serde_json::from_str(&std::fs::read_to_string(path).expect("layout file")).expect("JSON")
}

/// Every topic the layout refers to: `topic`, `topicPath` and the topic part of plot paths.
fn referenced(v: &Value, out: &mut Vec<String>) {
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                match (k.as_str(), x.as_str()) {
                    ("topic" | "topicPath", Some(t)) => out.push(t.to_string()),
                    ("value", Some(path)) => {
                        let topic = path.split('.').next().unwrap_or(path);
                        out.push(topic.to_string());
                    }
                    _ => referenced(x, out),
                }
            }
        }
        Value::Array(a) => a.iter().for_each(|x| referenced(x, out)),
        _ => {}
    }
}

fn plot_paths(v: &Value, out: &mut Vec<String>) {
    match v {
        Value::Object(m) => {
            for (k, x) in m {
                match (k.as_str(), x.as_str()) {
                    ("value", Some(p)) => out.push(p.to_string()),
                    _ => plot_paths(x, out),
                }
            }
        }
        Value::Array(a) => a.iter().for_each(|x| plot_paths(x, out)),
        _ => {}
    }
}

#[test]
fn the_layout_names_only_advertised_topics() {
    let robot = touchplan_record::context::Robot::from_urdf_file(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config/robot/crops9.urdf"
    )))
    .expect("urdf");
    let table = ChannelTable::new(Some(&robot));
    let advertised: Vec<&str> = table.channels.iter().map(|c| c.topic.as_str()).collect();
    let v = layout();
    let mut topics = Vec::new();
    referenced(&v["configById"], &mut topics);
    assert!(topics.len() >= 5, "found only {topics:?}");
    for t in &topics {
        assert!(advertised.contains(&t.as_str()), "{t} is not advertised");
    }
    // The plotted fields are properties of their channels' schemas.
    let mut plots = Vec::new();
    plot_paths(&v["configById"], &mut plots);
    assert!(!plots.is_empty());
    for path in &plots {
        let (topic, rest) = path.split_once('.').expect("topic.field");
        let field = rest.split(['[', '.']).next().expect("field");
        let c = table
            .channels
            .iter()
            .find(|c| c.topic == topic)
            .unwrap_or_else(|| panic!("{topic}"));
        assert!(
            c.schema.contains(&format!("\"{field}\"")),
            "{path}: {topic} has no field {field}"
        );
    }
}
