//! Key paths (`material[1].density`) and their places in the file.
//!
//! The TOML parser gives byte spans; serde errors carry a span but no key path, and the
//! validation pass knows key paths but not spans. An index of every key and value of the parsed
//! document, with its path and spans, converts one into the other.

use std::fmt;
use std::ops::Range;

use toml::de::{DeTable, DeValue};

/// One step of a key path.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum Segment {
    /// A table key.
    Key(String),
    /// A 0-based array index.
    Index(usize),
}

/// A dotted key path from the document root; array indices are 0-based.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub(crate) struct KeyPath(Vec<Segment>);

impl KeyPath {
    /// The document root.
    pub(crate) fn root() -> Self {
        Self(Vec::new())
    }

    /// This path followed by table key `key`.
    pub(crate) fn key(&self, key: &str) -> Self {
        let mut out = self.clone();
        out.0.push(Segment::Key(key.to_owned()));
        out
    }

    /// This path followed by array index `index`.
    pub(crate) fn index(&self, index: usize) -> Self {
        let mut out = self.clone();
        out.0.push(Segment::Index(index));
        out
    }

    /// Whether this is the root (no key).
    pub(crate) fn is_root(&self) -> bool {
        self.0.is_empty()
    }

    fn is_prefix_of(&self, other: &Self) -> bool {
        other.0.len() >= self.0.len() && other.0[..self.0.len()] == self.0[..]
    }
}

impl fmt::Display for KeyPath {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, segment) in self.0.iter().enumerate() {
            match segment {
                Segment::Key(key) if i == 0 => write!(f, "{key}")?,
                Segment::Key(key) => write!(f, ".{key}")?,
                Segment::Index(index) => write!(f, "[{index}]")?,
            }
        }
        Ok(())
    }
}

/// One key or array element of the document.
struct Entry {
    path: KeyPath,
    key_span: Option<Range<usize>>,
    value_span: Range<usize>,
}

/// Every key and value of a parsed document with its path and spans.
pub(crate) struct SpanIndex {
    entries: Vec<Entry>,
}

impl SpanIndex {
    /// Indexes a parsed document.
    pub(crate) fn build(root: &DeTable<'_>) -> Self {
        let mut entries = Vec::new();
        index_table(root, &KeyPath::root(), &mut entries);
        Self { entries }
    }

    /// The path of the key or value at `span`: the key whose span is exactly `span` (serde
    /// reports unknown keys there), else the deepest value whose span contains `span`.
    pub(crate) fn path_at(&self, span: &Range<usize>) -> KeyPath {
        if let Some(entry) = self.entries.iter().find(|e| e.key_span.as_ref() == Some(span)) {
            return entry.path.clone();
        }
        self.entries
            .iter()
            .filter(|e| e.value_span.start <= span.start && span.end <= e.value_span.end)
            .min_by_key(|e| (e.value_span.len(), usize::MAX - e.path.0.len()))
            .map(|e| e.path.clone())
            .unwrap_or_default()
    }

    /// The span of the value at `path`, or, when the path is not in the file (a missing key,
    /// a default), of the deepest enclosing table that is.
    pub(crate) fn span_of(&self, path: &KeyPath) -> Option<Range<usize>> {
        self.entries
            .iter()
            .filter(|e| e.path.is_prefix_of(path))
            .max_by_key(|e| e.path.0.len())
            .map(|e| e.value_span.clone())
    }
}

fn index_table(table: &DeTable<'_>, path: &KeyPath, out: &mut Vec<Entry>) {
    for (key, value) in table.iter() {
        let child = path.key(key.get_ref());
        out.push(Entry {
            path: child.clone(),
            key_span: Some(key.span()),
            value_span: value.span(),
        });
        index_value(value.get_ref(), &child, out);
    }
}

fn index_value(value: &DeValue<'_>, path: &KeyPath, out: &mut Vec<Entry>) {
    match value {
        DeValue::Table(table) => index_table(table, path, out),
        DeValue::Array(array) => {
            for (i, item) in array.iter().enumerate() {
                let child = path.index(i);
                out.push(Entry {
                    path: child.clone(),
                    key_span: None,
                    value_span: item.span(),
                });
                index_value(item.get_ref(), &child, out);
            }
        }
        _ => {}
    }
}

/// Levenshtein distance between two short words (key names), by characters.
pub(crate) fn edit_distance(a: &str, b: &str) -> usize {
    let a: Vec<char> = a.chars().collect();
    let b: Vec<char> = b.chars().collect();
    let mut previous: Vec<usize> = (0..=b.len()).collect();
    let mut current = vec![0; b.len() + 1];
    for (i, ca) in a.iter().enumerate() {
        current[0] = i + 1;
        for (j, cb) in b.iter().enumerate() {
            let substitution = previous[j] + usize::from(ca != cb);
            current[j + 1] = substitution.min(previous[j + 1] + 1).min(current[j] + 1);
        }
        std::mem::swap(&mut previous, &mut current);
    }
    previous[b.len()]
}

/// The candidate nearest to `word` if it is near enough to be a likely typo: at most 2 edits,
/// and fewer than half the word's length (so `x` does not "suggest" `dt`). Also used by the
/// study files of `ballast study` for their own keys.
pub fn nearest<'a>(word: &str, candidates: &[&'a str]) -> Option<&'a str> {
    let lower = word.to_lowercase();
    candidates
        .iter()
        .map(|c| (edit_distance(&lower, c), *c))
        .filter(|(d, c)| *d <= 2 && 2 * *d < word.chars().count().max(c.len()))
        .min_by_key(|(d, _)| *d)
        .map(|(_, c)| c)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edit_distance_counts_edits() {
        assert_eq!(edit_distance("densty", "density"), 1);
        assert_eq!(edit_distance("kitten", "sitting"), 3);
        assert_eq!(edit_distance("", "abc"), 3);
        assert_eq!(nearest("densty", &["name", "density"]), Some("density"));
        assert_eq!(nearest("zzz", &["name", "density"]), None);
        assert_eq!(nearest("Density", &["density"]), Some("density"));
    }

    #[test]
    fn paths_and_spans_round_trip() {
        let text = "[[material]]\nname = \"a\"\n[[material]]\nname = \"b\"\ndensity = 3\n";
        let doc = DeTable::parse(text).unwrap();
        let index = SpanIndex::build(doc.get_ref());
        let path = KeyPath::root().key("material").index(1).key("density");
        assert_eq!(path.to_string(), "material[1].density");
        let span = index.span_of(&path).unwrap();
        assert_eq!(&text[span.clone()], "3");
        assert_eq!(index.path_at(&span), path);
        // A missing key points at its table.
        let missing = KeyPath::root().key("material").index(0).key("density");
        assert_eq!(&text[index.span_of(&missing).unwrap()], "[[material]]");
    }
}
