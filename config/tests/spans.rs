//! The span index against an independent parse: for every leaf key of the
//! shipped files, the text at `value_span(key)` is that key's value, and
//! `key_at` of that position gives the key back.

use cogmap_config::builtin;
use cogmap_config::span::SpanIndex;

/// `(dotted key with [i] indices, value)` for every leaf of a TOML value.
fn leaves(prefix: &str, value: &toml::Value, out: &mut Vec<(String, toml::Value)>) {
    match value {
        toml::Value::Table(t) => {
            for (k, v) in t {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                leaves(&key, v, out);
            }
        }
        toml::Value::Array(items)
            if items.iter().all(toml::Value::is_table) && !items.is_empty() =>
        {
            for (i, item) in items.iter().enumerate() {
                leaves(&format!("{prefix}[{i}]"), item, out);
            }
        }
        other => out.push((prefix.to_string(), other.clone())),
    }
}

fn check(name: &str, src: &str) -> usize {
    let document: toml::Table = toml::from_str(src).unwrap_or_else(|e| panic!("{name}: {e}"));
    let mut all = Vec::new();
    leaves("", &toml::Value::Table(document), &mut all);
    let index = SpanIndex::new(src);
    for (key, value) in &all {
        let span = index
            .value_span(key)
            .unwrap_or_else(|| panic!("{name}: no span for {key}"));
        let text = &src[span.clone()];
        let reparsed: toml::Table = toml::from_str(&format!("v = {text}"))
            .unwrap_or_else(|e| panic!("{name}: {key}: `{text}`: {e}"));
        assert_eq!(&reparsed["v"], value, "{name}: {key} spans `{text}`");
        assert_eq!(
            index.key_at(span.start).as_deref(),
            Some(key.as_str()),
            "{name}"
        );
    }
    all.len()
}

#[test]
fn value_spans_hold_the_values_of_every_shipped_file() {
    let mut checked = 0;
    // The simulator's built-in worlds are TOML files of the same kind.
    let worlds = [
        ("lab", include_str!("../../drivers/sim/worlds/lab.toml")),
        (
            "office",
            include_str!("../../drivers/sim/worlds/office.toml"),
        ),
        (
            "corridor",
            include_str!("../../drivers/sim/worlds/corridor.toml"),
        ),
    ];
    for (name, text) in builtin::ROBOT_PRESETS.iter().chain(&worlds) {
        checked += check(name, text);
    }
    for (name, text) in [
        ("khepera-sim", include_str!("../examples/khepera-sim.toml")),
        (
            "nomad200-sim",
            include_str!("../examples/nomad200-sim.toml"),
        ),
        (
            "khepera-serial",
            include_str!("../examples/khepera-serial.toml"),
        ),
    ] {
        checked += check(name, text);
    }
    assert!(checked > 400, "{checked} keys checked");
}
