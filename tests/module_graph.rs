//! The library's modules depend on each other in one direction: a module
//! graph of src/ (top-level modules, from the `crate::` paths each file
//! names outside its tests) has no circle, and the file-format layers
//! (pattern, body/skin, body/motion) name nothing of the project above
//! geometry. A `use` that closes a circle fails here, naming it.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let p = entry.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|e| e == "rs") {
            out.push(p);
        }
    }
}

/// The top-level modules a file's code (before any `#[cfg(test)]`) names by
/// `crate::NAME` or in `use crate::{NAME, ...}`.
fn named_modules(text: &str) -> BTreeSet<String> {
    let code = text.split("#[cfg(test)]").next().unwrap_or("");
    let mut out = BTreeSet::new();
    let ident = |s: &str| s.chars().take_while(|c| c.is_ascii_alphanumeric() || *c == '_').collect::<String>();
    for (i, _) in code.match_indices("crate::") {
        let rest = &code[i + "crate::".len()..];
        if let Some(group) = rest.strip_prefix('{') {
            for part in group.split('}').next().unwrap_or("").split(',') {
                out.insert(ident(part.trim()));
            }
        } else {
            out.insert(ident(rest));
        }
    }
    out.retain(|m| !m.is_empty());
    out
}

fn src() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("src")
}

/// Edges between top-level modules (lib.rs and main.rs, the roots, left out).
fn graph() -> BTreeMap<String, BTreeSet<String>> {
    let mut files = Vec::new();
    rust_files(&src(), &mut files);
    let mut edges: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    let modules: BTreeSet<String> = files.iter().map(|f| top_module(f)).collect();
    for f in &files {
        let from = top_module(f);
        if from == "lib" || from == "main" {
            continue;
        }
        let text = std::fs::read_to_string(f).unwrap();
        let to = edges.entry(from.clone()).or_default();
        to.extend(named_modules(&text).into_iter().filter(|m| *m != from && modules.contains(m)));
    }
    edges
}

fn top_module(file: &Path) -> String {
    let rel = file.strip_prefix(src()).unwrap();
    rel.components().next().unwrap().as_os_str().to_string_lossy().trim_end_matches(".rs").to_string()
}

/// A circle through `start`, if any (depth-first).
fn circle_from(edges: &BTreeMap<String, BTreeSet<String>>, start: &str) -> Option<Vec<String>> {
    fn walk(edges: &BTreeMap<String, BTreeSet<String>>, start: &str, at: &str, path: &mut Vec<String>, seen: &mut BTreeSet<String>) -> bool {
        for next in edges.get(at).into_iter().flatten() {
            if next == start {
                path.push(next.clone());
                return true;
            }
            if seen.insert(next.clone()) {
                path.push(next.clone());
                if walk(edges, start, next, path, seen) {
                    return true;
                }
                path.pop();
            }
        }
        false
    }
    let mut path = vec![start.to_string()];
    walk(edges, start, start, &mut path, &mut BTreeSet::new()).then_some(path)
}

#[test]
fn the_module_graph_has_no_circle() {
    let edges = graph();
    assert!(edges.len() > 10, "read too few modules: {edges:?}");
    assert!(edges["model"].contains("scene") && edges["body"].contains("scene"), "the graph reader lost known edges: {edges:?}");
    for m in edges.keys() {
        if let Some(c) = circle_from(&edges, m) {
            panic!("a circle of modules: {}", c.join(" -> "));
        }
    }
}

/// The sibling files of folder `dir` (a module's `mod.rs` left out, as the
/// folder's root) that each file names: `super::NAME` or `crate::FOLDER::NAME`.
fn folder_graph(dir: &Path) -> BTreeMap<String, BTreeSet<String>> {
    let folder = dir.file_name().unwrap().to_string_lossy().to_string();
    let stem = |p: &Path| p.file_stem().unwrap().to_string_lossy().to_string();
    let files: Vec<PathBuf> = std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().path()).filter(|p| p.extension().is_some_and(|e| e == "rs")).collect();
    let siblings: BTreeSet<String> = files.iter().map(|f| stem(f)).filter(|s| s != "mod").collect();
    let ident = |s: &str| s.chars().take_while(|c| c.is_ascii_alphanumeric() || *c == '_').collect::<String>();
    let mut edges = BTreeMap::new();
    for f in files.iter().filter(|f| stem(f) != "mod") {
        let text = std::fs::read_to_string(f).unwrap();
        let code = text.split("#[cfg(test)]").next().unwrap_or("");
        let mut to = BTreeSet::new();
        for prefix in ["super::".to_string(), format!("crate::{folder}::")] {
            for (i, _) in code.match_indices(prefix.as_str()) {
                let rest = &code[i + prefix.len()..];
                let names: Vec<String> = match rest.strip_prefix('{') {
                    Some(group) => group.split('}').next().unwrap_or("").split(',').map(|p| ident(p.trim())).collect(),
                    None => vec![ident(rest)],
                };
                to.extend(names.into_iter().filter(|n| siblings.contains(n) && *n != stem(f)));
            }
        }
        edges.insert(stem(f), to);
    }
    edges
}

/// Guards src/sweep/jobs.rs <-> spec.rs (the spec called the job planner
/// to check itself): inside each folder, the files name each other in one direction too.
#[test]
fn no_folder_has_a_circle_of_files() {
    let mut dirs = Vec::new();
    fn walk(d: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(d).unwrap().map(|e| e.unwrap().path()).filter(|p| p.is_dir()) {
            out.push(e.clone());
            walk(&e, out);
        }
    }
    walk(&src(), &mut dirs);
    let sweep = folder_graph(&src().join("sweep"));
    assert!(sweep["jobs"].contains("spec") && sweep["local"].contains("results"), "the folder reader lost known edges: {sweep:?}");
    for d in dirs {
        let edges = folder_graph(&d);
        for m in edges.keys() {
            if let Some(c) = circle_from(&edges, m) {
                panic!("a circle of files in {}: {}", d.display(), c.join(" -> "));
            }
        }
    }
}

#[test]
fn file_format_layers_name_nothing_above_geometry() {
    let root = src();
    let layers = [root.join("body/skin.rs"), root.join("body/motion.rs")];
    let mut files = layers.to_vec();
    rust_files(&root.join("pattern"), &mut files);
    for f in &files {
        let named = named_modules(&std::fs::read_to_string(f).unwrap());
        let above: Vec<&String> = named.iter().filter(|m| m.as_str() != "geometry").collect();
        assert!(above.is_empty(), "{} names {above:?} (only geometry is below it)", f.display());
    }
}

/// The reader itself: it sees a `crate::` path and a grouped `use`.
#[test]
fn the_module_reader_sees_paths_and_groups() {
    let m = named_modules("use crate::{scene::Body, geometry};\nfn f() { crate::model::Model::build(x); }\n#[cfg(test)]\nuse crate::runner;");
    assert_eq!(m, ["geometry", "model", "scene"].map(String::from).into_iter().collect());
}

/// Each function in `text` (a Rust file) with its name, first line and
/// length in lines: from its `fn` line to the line where its body's braces
/// close (strings, chars and line comments left out of the count).
fn function_lengths(text: &str) -> Vec<(String, usize, usize)> {
    let lines: Vec<&str> = text.lines().collect();
    let code_braces = |line: &str| -> i64 {
        let line = line.split("//").next().unwrap_or("");
        let (mut depth, mut in_str, mut prev) = (0i64, false, ' ');
        let mut chars = line.chars().peekable();
        while let Some(c) = chars.next() {
            match c {
                '"' if prev != '\\' => in_str = !in_str,
                // A char literal such as '{': skip it.
                '\'' if !in_str && chars.clone().nth(1) == Some('\'') => {
                    chars.next();
                    chars.next();
                }
                '{' if !in_str => depth += 1,
                '}' if !in_str => depth -= 1,
                _ => {}
            }
            prev = c;
        }
        depth
    };
    let mut out = Vec::new();
    for (i, line) in lines.iter().enumerate() {
        let t = line.trim_start();
        let t = ["pub(crate) ", "pub(super) ", "pub "].iter().fold(t, |t, p| t.strip_prefix(p).unwrap_or(t));
        let t = ["const ", "unsafe ", "async "].iter().fold(t, |t, p| t.strip_prefix(p).unwrap_or(t));
        let Some(rest) = t.strip_prefix("fn ") else { continue };
        let name: String = rest.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
        let (mut depth, mut opened) = (0i64, false);
        for (j, l) in lines.iter().enumerate().skip(i) {
            if !opened && l.contains(';') && !l.contains('{') {
                break; // a declaration without a body
            }
            depth += code_braces(l);
            opened |= l.contains('{');
            if opened && depth <= 0 {
                out.push((name.clone(), i + 1, j - i + 1));
                break;
            }
        }
    }
    out
}

/// Functions do one thing: none in src/ over 80 lines (issue 33). One that
/// grows past it fails here, by file, line and name.
#[test]
fn no_function_in_src_is_over_80_lines() {
    let mut files = Vec::new();
    rust_files(&src(), &mut files);
    let mut long = Vec::new();
    for f in &files {
        for (name, line, len) in function_lengths(&std::fs::read_to_string(f).unwrap()) {
            if len > 80 {
                long.push(format!("{}:{line} {name} ({len} lines)", f.strip_prefix(src()).unwrap().display()));
            }
        }
    }
    assert!(long.is_empty(), "split these by what they do: {long:#?}");
}

#[test]
fn the_function_measure_counts_a_body_and_skips_braces_in_strings() {
    let text = "fn a() {\n    let s = \"{{\";\n    let c = '{';\n    if x {\n    }\n}\nfn decl();\npub fn b() {}\n";
    assert_eq!(function_lengths(text), vec![("a".to_string(), 1, 6), ("b".to_string(), 8, 1)]);
}
