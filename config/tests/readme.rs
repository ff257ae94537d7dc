//! `config/README.md` documents every key of the sections this crate owns
//! and of robot files: a key added to the code without a line in the README
//! fails here.

use cogmap_config::{Config, RobotModel};

const README: &str = include_str!("../README.md");

/// The dotted leaf keys of a TOML table (arrays of tables by their element keys).
fn leaf_keys(prefix: &str, value: &toml::Value, out: &mut Vec<String>) {
    match value {
        toml::Value::Table(table) => {
            for (k, v) in table {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                leaf_keys(&key, v, out);
            }
        }
        toml::Value::Array(items)
            if items.iter().all(toml::Value::is_table) && !items.is_empty() =>
        {
            leaf_keys(prefix, &items[0], out)
        }
        _ => out.push(prefix.to_string()),
    }
}

/// The README text of the `### [section]` heading up to the next heading.
fn section_text(heading: &str) -> &'static str {
    let start = README
        .find(&format!("### `[{heading}]`"))
        .unwrap_or_else(|| panic!("README has no section [{heading}]"));
    let rest = &README[start + 4..];
    let end = rest.find("\n### ").unwrap_or(rest.len());
    &rest[..end]
}

#[test]
fn every_key_of_the_owned_sections_is_documented() {
    let mut config = Config::default();
    // A non-empty policy table so that `policy` shows up as a key.
    config.supervisor.policy.insert(
        "motion".into(),
        cogmap_config::schema::RestartPolicy::Permanent,
    );
    let value = toml::Value::try_from(&config).expect("config serializes");
    for section in [
        "robot",
        "driver",
        "sim",
        "rates",
        "supervisor",
        "state",
        "log",
    ] {
        let mut keys = Vec::new();
        leaf_keys("", &value[section], &mut keys);
        for key in keys {
            let (heading, leaf) = match key.split_once('.') {
                Some((sub, leaf)) if section == "sim" => (format!("sim.{sub}"), leaf.to_string()),
                Some((table, _)) => (section.to_string(), table.to_string()),
                None => (section.to_string(), key.clone()),
            };
            assert!(
                section_text(&heading).contains(&format!("| `{leaf}` |")),
                "README section [{heading}] does not document `{leaf}`"
            );
        }
    }
}

#[test]
fn every_robot_file_key_is_documented() {
    // The learner's part, every field written out, and the preset's text,
    // which holds the simulator's figures as well.
    let model = RobotModel::resolve("nomad200").expect("preset");
    let value = toml::Value::try_from(&model).expect("model serializes");
    let mut keys = Vec::new();
    leaf_keys("", &value, &mut keys);
    let text = cogmap_config::builtin::robot_preset("nomad200").expect("preset");
    let written: toml::Value = toml::from_str(text).expect("preset parses");
    leaf_keys("", &written, &mut keys);
    keys.sort();
    keys.dedup();
    assert!(keys.len() > 20, "{keys:?}");
    for key in ["ir.noise_abs", "sonar.phantom_probability", "sensor.gain"] {
        assert!(keys.iter().any(|k| k == key), "{key} in {keys:?}");
    }
    for key in keys {
        assert!(
            README.contains(&format!("`{key}`")),
            "README does not document robot key `{key}`"
        );
    }
}
