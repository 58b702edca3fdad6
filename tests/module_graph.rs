//! The library's modules depend on each other in one direction. src/ is
//! grouped by layer (LAYERS, bottom first: a folder of modules such as
//! inputs/ or a module on its own such as model/); a module names only
//! modules of its own layer or below (the `crate::` paths each file names
//! outside its tests); the module graph has no circle; and the file-format
//! layers (pattern, body/skin, body/motion) name nothing of the project
//! above geometry. A `use` that runs up a layer or closes a circle fails
//! here, naming it.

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

/// The layers of src/, bottom first: each a folder of modules or a module on its own.
const LAYERS: [&str; 9] = ["geometry", "inputs", "model", "collision", "metrics", "backends", "runner", "outputs", "app"];
/// The layers that are folders of modules (src/LAYER/MODULE).
const LAYER_FOLDERS: [&str; 4] = ["inputs", "backends", "outputs", "app"];

/// The module a `crate::` path names: `scene` for `scene::Body` and for
/// `inputs::scene::Body` alike (lib.rs re-exports each module by its name).
fn module_named(path: &str) -> String {
    let ident = |s: &str| s.chars().take_while(|c| c.is_ascii_alphanumeric() || *c == '_').collect::<String>();
    let first = ident(path);
    match path[first.len()..].strip_prefix("::") {
        Some(rest) if LAYER_FOLDERS.contains(&first.as_str()) => ident(rest),
        _ => first,
    }
}

/// `path` without a leading layer folder (`inputs::scene` -> `scene`).
fn below_layer(path: &str) -> &str {
    LAYER_FOLDERS.iter().find_map(|l| path.strip_prefix(l).and_then(|r| r.strip_prefix("::"))).unwrap_or(path)
}

/// The modules a file's code (before any `#[cfg(test)]`) names by
/// `crate::NAME` or in `use crate::{NAME, ...}`.
fn named_modules(text: &str) -> BTreeSet<String> {
    let code = text.split("#[cfg(test)]").next().unwrap_or("");
    let mut out = BTreeSet::new();
    for (i, _) in code.match_indices("crate::") {
        let rest = below_layer(&code[i + "crate::".len()..]);
        if let Some(group) = rest.strip_prefix('{') {
            for part in group.split('}').next().unwrap_or("").split(',') {
                out.insert(module_named(part.trim()));
            }
        } else {
            out.insert(module_named(rest));
        }
    }
    out.retain(|m| !m.is_empty());
    out
}

fn src() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("src")
}

/// Edges between modules (lib.rs and main.rs, the roots, left out).
fn graph() -> BTreeMap<String, BTreeSet<String>> {
    let mut files = Vec::new();
    rust_files(&src(), &mut files);
    let mut edges: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    let modules: BTreeSet<String> = files.iter().map(|f| module_of(f).0).collect();
    for f in &files {
        let from = module_of(f).0;
        if from == "lib" || from == "main" {
            continue;
        }
        let text = std::fs::read_to_string(f).unwrap();
        let to = edges.entry(from.clone()).or_default();
        to.extend(named_modules(&text).into_iter().filter(|m| *m != from && modules.contains(m)));
    }
    edges
}

/// A file's module and the layer it lies in: src/LAYER/MODULE/... in a
/// layer folder, else src/MODULE/... (its own layer).
fn module_of(file: &Path) -> (String, String) {
    let rel = file.strip_prefix(src()).unwrap();
    let parts: Vec<String> = rel.components().map(|c| c.as_os_str().to_string_lossy().trim_end_matches(".rs").to_string()).collect();
    match parts.as_slice() {
        [layer, module, ..] if LAYER_FOLDERS.contains(&layer.as_str()) && module != "mod" => (module.clone(), layer.clone()),
        [first, ..] => (first.clone(), first.clone()),
        [] => unreachable!("a file under src/"),
    }
}

/// Every module's layer, from where its files lie.
fn layers_of_modules() -> BTreeMap<String, String> {
    let mut files = Vec::new();
    rust_files(&src(), &mut files);
    files.iter().map(|f| module_of(f)).collect()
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
    assert!(
        edges["model"].contains("scene") && edges["body"].contains("scene") && edges["report"].contains("runner"),
        "the graph reader lost known edges: {edges:?}"
    );
    for m in edges.keys() {
        if let Some(c) = circle_from(&edges, m) {
            panic!("a circle of modules: {}", c.join(" -> "));
        }
    }
}

/// Every entry of src/ (but the roots lib.rs and main.rs) is a layer: a
/// new module goes into the layer it belongs to, not beside them.
#[test]
fn every_entry_of_src_is_a_layer() {
    for e in std::fs::read_dir(src()).unwrap() {
        let name = e.unwrap().file_name().to_string_lossy().trim_end_matches(".rs").to_string();
        assert!(name == "lib" || name == "main" || LAYERS.contains(&name.as_str()), "src/{name} is in no layer of {LAYERS:?}");
    }
    for folder in LAYER_FOLDERS {
        assert!(src().join(folder).join("mod.rs").is_file(), "src/{folder}/mod.rs");
    }
}

/// No module names a module of a higher layer (inputs naming the model, a
/// backend naming the runner, an output naming the app).
#[test]
fn no_module_names_a_higher_layer() {
    let layer_of = layers_of_modules();
    let rank = |layer: &str| LAYERS.iter().position(|l| *l == layer).unwrap_or_else(|| panic!("{layer} is no layer"));
    let mut files = Vec::new();
    rust_files(&src(), &mut files);
    let mut upward = Vec::new();
    for f in &files {
        let (module, layer) = module_of(f);
        if module == "lib" || module == "main" {
            continue;
        }
        for named in named_modules(&std::fs::read_to_string(f).unwrap()) {
            if let Some(to) = layer_of.get(&named).filter(|to| rank(to) > rank(&layer)) {
                upward.push(format!("{} ({layer}) names {named} ({to})", f.strip_prefix(src()).unwrap().display()));
            }
        }
    }
    assert!(
        layer_of.get("scene").is_some_and(|l| l == "inputs") && layer_of.get("runner").is_some_and(|l| l == "runner"),
        "the layer reader lost known modules: {layer_of:?}"
    );
    assert!(upward.is_empty(), "imports that run up a layer:\n{}", upward.join("\n"));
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

/// Guards src/app/sweep/jobs.rs <-> spec.rs (the spec called the job planner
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
    let sweep = folder_graph(&src().join("app/sweep"));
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
    let layers = [root.join("inputs/body/skin.rs"), root.join("inputs/body/motion.rs")];
    let mut files = layers.to_vec();
    rust_files(&root.join("inputs/pattern"), &mut files);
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
    let m = named_modules("use crate::inputs::body::Body;\nuse crate::{backends::cpu, metrics};\nuse crate::app::{sweep, dress};");
    assert_eq!(m, ["body", "cpu", "dress", "metrics", "sweep"].map(String::from).into_iter().collect(), "a layer's path names its module");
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
