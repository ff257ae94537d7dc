//! Where keys are in TOML source text, so that every error can name a line
//! and column.
//!
//! serde reports a type or unknown-key error with the byte span of the bad
//! token but without its key path; validation reports a key path but no span.
//! [`SpanIndex`] is a second, spanned parse of the same text
//! (`toml::de::DeTable`) that answers both questions: which dotted key holds a
//! byte offset, and where the value of a dotted key is written.

use std::ops::Range;

use toml::de::{DeTable, DeValue};
use toml::Spanned;

/// One step of a key path: a table key or an array index.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Segment {
    Key(String),
    Index(usize),
}

/// Splits `obstacle[3].rect` into `obstacle`, `[3]`, `rect`.
fn parse_path(path: &str) -> Vec<Segment> {
    let mut segments = Vec::new();
    for part in path.split('.').filter(|p| !p.is_empty()) {
        let (name, mut rest) = match part.find('[') {
            Some(i) => (&part[..i], &part[i..]),
            None => (part, ""),
        };
        if !name.is_empty() {
            segments.push(Segment::Key(name.to_string()));
        }
        while let Some(stripped) = rest.strip_prefix('[') {
            let Some(end) = stripped.find(']') else { break };
            if let Ok(i) = stripped[..end].parse() {
                segments.push(Segment::Index(i));
            }
            rest = &stripped[end + 1..];
        }
    }
    segments
}

fn format_path(segments: &[Segment]) -> String {
    let mut out = String::new();
    for s in segments {
        match s {
            Segment::Key(k) => {
                if !out.is_empty() {
                    out.push('.');
                }
                out.push_str(k);
            }
            Segment::Index(i) => out.push_str(&format!("[{i}]")),
        }
    }
    out
}

fn contains(span: &Range<usize>, offset: usize) -> bool {
    span.start <= offset && offset < span.end.max(span.start + 1)
}

/// A spanned parse of a TOML document, as complete as its syntax allows.
pub struct SpanIndex<'a> {
    root: Option<Spanned<DeTable<'a>>>,
}

impl<'a> SpanIndex<'a> {
    /// Parses `src`, recovering from syntax errors (reported by the typed
    /// parse) so that even a syntax error inside a value can name its key.
    pub fn new(src: &'a str) -> Self {
        SpanIndex {
            root: Some(DeTable::parse_recoverable(src).0),
        }
    }

    /// The dotted path of the innermost key whose key or value holds `offset`.
    pub fn key_at(&self, offset: usize) -> Option<String> {
        let root = self.root.as_ref()?;
        let mut path = Vec::new();
        find_in_table(root.get_ref(), offset, &mut path).then(|| format_path(&path))
    }

    /// The span of the value of dotted key `path`; when the key is not
    /// written (a default is in force), the span of its nearest written
    /// ancestor. `None` when not even the first segment is written.
    pub fn value_span(&self, path: &str) -> Option<Range<usize>> {
        let root = self.root.as_ref()?;
        let mut best = None;
        let mut current: &DeValue<'a> = &DeValue::Boolean(false);
        for (depth, segment) in parse_path(path).iter().enumerate() {
            let next = match (segment, depth) {
                (Segment::Key(k), 0) => root.get_ref().get_key_value(k.as_str()),
                (Segment::Key(k), _) => match current {
                    DeValue::Table(t) => t.get_key_value(k.as_str()),
                    _ => None,
                },
                (Segment::Index(i), _) => {
                    let item = match current {
                        DeValue::Array(a) => a.get(*i),
                        _ => None,
                    };
                    match item {
                        Some(v) => {
                            best = Some(v.span());
                            current = v.get_ref();
                            continue;
                        }
                        None => break,
                    }
                }
            };
            match next {
                Some((key, value)) => {
                    best = Some(value_span_or_key(key, value));
                    current = value.get_ref();
                }
                None => break,
            }
        }
        best
    }
}

/// A value's span, or its key's when the value has none of its own (an
/// implicit table made by a dotted key has an empty span).
fn value_span_or_key(
    key: &Spanned<std::borrow::Cow<'_, str>>,
    value: &Spanned<DeValue<'_>>,
) -> Range<usize> {
    let span = value.span();
    if span.is_empty() {
        key.span()
    } else {
        span
    }
}

fn find_in_table(table: &DeTable<'_>, offset: usize, path: &mut Vec<Segment>) -> bool {
    for (key, value) in table.iter() {
        path.push(Segment::Key(key.get_ref().to_string()));
        // Children of a `[section]` lie outside the header's span: look inside first.
        match value.get_ref() {
            DeValue::Table(t) if find_in_table(t, offset, path) => return true,
            // Index into arrays of tables only: a scalar array is one value.
            DeValue::Array(a) if a.iter().any(|item| item.get_ref().is_table()) => {
                for (i, item) in a.iter().enumerate() {
                    path.push(Segment::Index(i));
                    if let DeValue::Table(t) = item.get_ref() {
                        if find_in_table(t, offset, path) {
                            return true;
                        }
                    }
                    if contains(&item.span(), offset) {
                        return true;
                    }
                    path.pop();
                }
            }
            _ => {}
        }
        if contains(&key.span(), offset) || contains(&value.span(), offset) {
            return true;
        }
        path.pop();
    }
    false
}

/// Line and column (1-based, columns in characters) of a byte offset.
pub fn line_col(src: &str, offset: usize) -> (usize, usize) {
    let mut offset = offset.min(src.len());
    while !src.is_char_boundary(offset) {
        offset -= 1;
    }
    let before = &src[..offset];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

#[cfg(test)]
mod tests {
    use super::*;

    const SRC: &str = "name = \"x\"\n[sim]\nseed = 3\nodometry.slip = 0.1\n\n[[obstacle]]\nrect = [1, 2, 3, 4]\n[[obstacle]]\nrect = [5, 6, 7, 8]\n";

    #[test]
    fn paths_split_into_keys_and_indices() {
        assert_eq!(
            parse_path("obstacle[3].rect"),
            vec![
                Segment::Key("obstacle".into()),
                Segment::Index(3),
                Segment::Key("rect".into())
            ]
        );
        assert_eq!(format_path(&parse_path("a.b[0][2].c")), "a.b[0][2].c");
    }

    #[test]
    fn key_at_finds_the_innermost_key() {
        let index = SpanIndex::new(SRC);
        let at = |needle: &str| SRC.find(needle).map(|o| index.key_at(o));
        assert_eq!(at("3\n"), Some(Some("sim.seed".into())));
        assert_eq!(at("0.1"), Some(Some("sim.odometry.slip".into())));
        assert_eq!(at("5, 6"), Some(Some("obstacle[1].rect".into())));
        assert_eq!(at("\"x\""), Some(Some("name".into())));
    }

    #[test]
    fn value_span_points_at_the_value_or_its_nearest_ancestor() {
        let index = SpanIndex::new(SRC);
        let text = |path: &str| index.value_span(path).map(|s| &SRC[s]);
        assert_eq!(text("sim.seed"), Some("3"));
        assert_eq!(text("sim.odometry.slip"), Some("0.1"));
        assert_eq!(text("obstacle[1].rect"), Some("[5, 6, 7, 8]"));
        // `sim.world` is not written: the `[sim]` header stands in.
        assert_eq!(text("sim.world"), Some("[sim]"));
        assert_eq!(text("robot.model"), None);
    }

    #[test]
    fn line_col_counts_from_one() {
        assert_eq!(line_col("ab\ncd", 0), (1, 1));
        assert_eq!(line_col("ab\ncd", 4), (2, 2));
        assert_eq!(line_col("é\nx", 3), (2, 1));
    }
}
