//! The repository documents itself: every `docs/….md` that a source file, script or document
//! names must exist in the repository (a fresh clone has nothing else to read), and nothing may
//! point outside it into the engineers' background material.

use std::path::{Path, PathBuf};

/// The repository root (the parent of the `tests` crate).
fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("repository root").to_path_buf()
}

/// Text files that may cite documents: sources, scripts, manifests and documents, outside build
/// output and version control.
fn text_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for entry in entries.flatten() {
        let path = entry.path();
        let name = entry.file_name();
        let name = name.to_string_lossy();
        if path.is_dir() {
            if !matches!(name.as_ref(), "target" | ".git" | "node_modules" | ".venv" | "pkg") && !name.starts_with('.')
            {
                text_files(&path, out);
            }
        } else if ["rs", "md", "toml", "sh", "html", "py", "pyi", "js"]
            .iter()
            .any(|ext| path.extension().is_some_and(|e| e == *ext))
            || name == "run"
        {
            out.push(path);
        }
    }
}

/// Every document under docs/ (a `.md` file) named in `text`.
fn cited_docs(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = text;
    while let Some(at) = rest.find("docs/") {
        let tail = &rest[at + 5..];
        let name: String = tail.chars().take_while(|c| c.is_ascii_alphanumeric() || *c == '-' || *c == '_').collect();
        if !name.is_empty() && tail[name.len()..].starts_with(".md") {
            out.push(format!("docs/{name}.md"));
        }
        rest = &rest[at + 5..];
    }
    out
}

#[test]
fn every_cited_document_exists() {
    let root = root();
    let mut files = Vec::new();
    text_files(&root, &mut files);
    assert!(files.len() > 50, "the walk found only {} files under {}", files.len(), root.display());
    // This file's own examples are not citations.
    let this_file = root.join("tests/tests/integration/docs.rs");
    let mut missing = Vec::new();
    for file in files.iter().filter(|f| **f != this_file) {
        let Ok(text) = std::fs::read_to_string(file) else { continue };
        for doc in cited_docs(&text) {
            // A document may also be cited relative to docs/ itself (a repository-relative path from the README,
            // "x.md" between documents); the repository-relative form is what is checked here.
            if !root.join(&doc).is_file() {
                missing.push(format!("{} cites {doc}", file.strip_prefix(&root).unwrap_or(file).display()));
            }
        }
    }
    missing.sort();
    missing.dedup();
    assert!(missing.is_empty(), "documents cited but not in the repository:\n{}", missing.join("\n"));
}

#[test]
fn nothing_points_outside_the_repository() {
    let root = root();
    let mut files = Vec::new();
    text_files(&root, &mut files);
    let this_file = root.join("tests/tests/integration/docs.rs");
    let needle = ["..", "/shared"].concat();
    let offenders: Vec<_> = files
        .iter()
        .filter(|f| **f != this_file)
        .filter(|f| std::fs::read_to_string(f).is_ok_and(|t| t.contains(&needle)))
        .map(|f| f.strip_prefix(&root).unwrap_or(f).display().to_string())
        .collect();
    assert!(offenders.is_empty(), "files that point outside the repository: {offenders:?}");
}

#[test]
fn the_scan_finds_citations() {
    // The scanner itself: a citation with a section mark, one in a link, and a near miss.
    let found = cited_docs("see docs/formats.md §1.3 and [x](docs/web.md); not docs/x.txt");
    assert_eq!(found, ["docs/formats.md", "docs/web.md"]);
}
