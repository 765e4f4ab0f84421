//! Regenerable sections of `docs/performance.md`: each command replaces the text between
//! `<!-- BEGIN name -->` and `<!-- END name -->` with its freshly measured tables and leaves
//! the prose around them alone.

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

#[cfg(test)]
mod tests {
    use super::*;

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
