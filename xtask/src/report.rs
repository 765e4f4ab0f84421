//! The tools every task reports with: regenerable sections of the docs (each command replaces
//! the text between `<!-- BEGIN name -->` and `<!-- END name -->` with its freshly measured
//! tables, atomically, and leaves the prose around them alone), one Markdown table writer, and
//! the order statistics (median, percentile) of measurements.

use std::path::Path;

use anyhow::{Context, bail};

/// Replaces the section `name` of the Markdown file at `path` with `body` (the markers are
/// appended at the end of the file if it does not have them yet).
pub fn replace_section(path: &Path, name: &str, body: &str) -> anyhow::Result<()> {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let begin = format!("<!-- BEGIN {name} -->");
    let end = format!("<!-- END {name} -->");
    let section = format!("{begin}\n{}\n{end}", body.trim_end());
    let updated = match (text.find(&begin), text.find(&end)) {
        (Some(b), Some(e)) if b < e => format!("{}{section}{}", &text[..b], &text[e + end.len()..]),
        (None, None) => format!("{}\n\n{section}\n", text.trim_end()),
        _ => bail!("{}: unbalanced markers of section `{name}`", path.display()),
    };
    let temporary = path.with_extension("md.tmp");
    std::fs::write(&temporary, updated).with_context(|| format!("writing {}", temporary.display()))?;
    std::fs::rename(&temporary, path).with_context(|| format!("replacing {}", path.display()))?;
    Ok(())
}

/// A Markdown table from a header and rows.
pub fn table(header: &[&str], rows: &[Vec<String>]) -> String {
    let mut out = format!("| {} |\n", header.join(" | "));
    out.push_str(&format!("|{}\n", "---|".repeat(header.len())));
    for row in rows {
        out.push_str(&format!("| {} |\n", row.join(" | ")));
    }
    out
}

/// The median of `values` (the upper of the two middle values for an even count); `None` when
/// empty. NaN sorts last.
pub fn median<T: Copy + PartialOrd>(values: &[T]) -> Option<T> {
    let mut sorted = values.to_vec();
    sorted.sort_by(|a, b| a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Greater));
    sorted.get(sorted.len() / 2).copied()
}

/// Percentile by nearest rank of sorted data (`q` in [0, 1]); NaN when empty.
pub fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((q * (sorted.len() - 1) as f64).round() as usize).min(sorted.len() - 1)]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_and_percentiles_by_rank() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(&[4, 1, 3, 2]), Some(3));
        assert_eq!(median::<f64>(&[]), None);
        let data = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert_eq!(percentile(&data, 0.0), 1.0);
        assert_eq!(percentile(&data, 0.5), 3.0);
        assert_eq!(percentile(&data, 1.0), 5.0);
        assert!(percentile(&[], 0.5).is_nan());
    }

    #[test]
    fn a_table_has_a_header_a_rule_and_one_line_per_row() {
        let t = table(&["a", "b"], &[vec!["1".into(), "2".into()]]);
        assert_eq!(t, "| a | b |\n|---|---|\n| 1 | 2 |\n");
    }

    #[test]
    fn replaces_only_the_named_section() {
        let dir = std::env::temp_dir().join(format!("xtask-doc-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("p.md");
        std::fs::write(&path, "intro\n<!-- BEGIN a -->\nold\n<!-- END a -->\nmiddle\n").unwrap();
        replace_section(&path, "a", "new").unwrap();
        replace_section(&path, "b", "appended").unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.starts_with("intro\n<!-- BEGIN a -->\nnew\n<!-- END a -->\nmiddle"));
        assert!(text.ends_with("<!-- BEGIN b -->\nappended\n<!-- END b -->\n"));
        assert!(!text.contains("old"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
