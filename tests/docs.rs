//! The README, ARCHITECTURE.md, CHANGELOG.md and the guide (docs/) stay
//! true: every relative link resolves, every `clothbench` command they show
//! parses, the scene key reference is the parser's, and the README's
//! five-minute tour runs (issue 48).
mod common;
use common::clothbench_bin;
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// README.md, ARCHITECTURE.md, CHANGELOG.md and every .md under docs/.
fn pages() -> Vec<PathBuf> {
    fn walk(d: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(d).unwrap().map(|e| e.unwrap().path()) {
            if e.is_dir() {
                walk(&e, out);
            } else if e.extension().is_some_and(|x| x == "md") {
                out.push(e);
            }
        }
    }
    let mut out: Vec<PathBuf> = ["README.md", "ARCHITECTURE.md", "CHANGELOG.md"].iter().map(|p| root().join(p)).collect();
    walk(&root().join("docs"), &mut out);
    out.sort();
    out
}

/// `(target)` of every `[text](target)` outside code blocks.
fn links(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut fenced = false;
    for line in text.lines() {
        if line.trim_start().starts_with("```") {
            fenced = !fenced;
            continue;
        }
        if fenced {
            continue;
        }
        let mut rest = line;
        while let Some(i) = rest.find("](") {
            let after = &rest[i + 2..];
            let Some(end) = after.find(')') else { break };
            out.push(after[..end].to_string());
            rest = &after[end..];
        }
    }
    out
}

#[test]
fn every_relative_link_in_the_readme_and_the_guide_resolves() {
    let mut broken = Vec::new();
    let mut checked = 0;
    for page in pages() {
        let text = std::fs::read_to_string(&page).unwrap();
        for target in links(&text) {
            // Not a link: `[x](a b)` in a table's prose.
            if target.starts_with("http") || target.starts_with("mailto:") || target.starts_with('#') || target.contains(char::is_whitespace) {
                continue;
            }
            let path = target.split('#').next().unwrap();
            checked += 1;
            if !page.parent().unwrap().join(path).exists() {
                broken.push(format!("{}: {target}", page.strip_prefix(root()).unwrap().display()));
            }
        }
    }
    assert!(checked >= 20, "only {checked} links found: the extraction is broken");
    assert!(broken.is_empty(), "broken links:\n{}", broken.join("\n"));
}

/// The `clothbench ...` lines of the ```sh blocks of README.md and docs/guide
/// (with `cargo run --release --` read as `clothbench`), less synopses
/// (lines with `[`, `|` or an UPPER-CASE placeholder).
fn shown_commands(page: &Path) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(page).unwrap();
    let mut out = Vec::new();
    let mut in_sh = false;
    for line in text.lines() {
        let t = line.trim();
        if t.starts_with("```") {
            in_sh = t == "```sh" || t == "```bash";
            continue;
        }
        if !in_sh {
            continue;
        }
        let command = t.split(" #").next().unwrap().trim();
        let command = command.strip_prefix("cargo run --release -- ").map(|c| format!("clothbench {c}")).unwrap_or(command.to_string());
        let Some(args) = command.strip_prefix("clothbench ") else { continue };
        let placeholder = args.split_whitespace().any(|w| w.len() > 1 && w.chars().all(|c| c.is_ascii_uppercase() || c == '_' || c == '.'));
        if args.contains('[') || args.contains('|') || args.contains("...") || placeholder {
            continue;
        }
        out.push(args.split_whitespace().map(str::to_string).collect());
    }
    out
}

#[test]
fn every_command_the_readme_and_the_guide_show_parses() {
    let mut pages: Vec<PathBuf> = pages().into_iter().filter(|p| p.starts_with(root().join("docs/guide"))).collect();
    pages.push(root().join("README.md"));
    let mut checked = 0;
    let mut bad = Vec::new();
    for page in pages {
        for args in shown_commands(&page) {
            checked += 1;
            let o = Command::new(clothbench_bin()).args(&args).env("CLOTHBENCH_CHECK_ARGS", "1").output().unwrap();
            if !o.status.success() {
                bad.push(format!("{}: clothbench {}: {}", page.display(), args.join(" "), String::from_utf8_lossy(&o.stderr).lines().next().unwrap_or("")));
            }
        }
    }
    assert!(checked >= 10, "only {checked} commands found: the extraction is broken");
    assert!(bad.is_empty(), "commands that do not parse:\n{}", bad.join("\n"));
}

#[test]
fn the_scene_key_reference_is_the_parsers() {
    let page = std::fs::read_to_string(root().join("docs/guide/scene-keys.md")).unwrap();
    let (_, rest) = page.split_once("<!-- generated: clothbench scene-keys -->\n").expect("the generated block's start marker");
    let (table, _) = rest.split_once("<!-- end generated -->").expect("the generated block's end marker");
    let o = Command::new(clothbench_bin()).arg("scene-keys").output().unwrap();
    let generated = String::from_utf8(o.stdout).unwrap();
    assert!(generated.lines().count() > 50, "{generated}");
    assert!(table == generated, "docs/guide/scene-keys.md differs from `clothbench scene-keys`: regenerate it.\nExpected:\n{generated}");
}

#[test]
fn the_readme_is_a_five_minute_read() {
    let text = std::fs::read_to_string(root().join("README.md")).unwrap();
    assert!(text.lines().count() <= 250, "README.md has {} lines", text.lines().count());
}

/// The README's tour, run as shown, in a scratch directory.
#[test]
fn the_readme_tour_runs() {
    let readme = root().join("README.md");
    let text = std::fs::read_to_string(&readme).unwrap();
    let tour = &text[text.find("## A five-minute tour").expect("the tour")..text.find("## The techniques").expect("the section after it")];
    let dir = std::env::temp_dir().join(format!("clothbench-tour-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    for shared in ["scenes", "sweeps"] {
        std::os::unix::fs::symlink(root().join(shared), dir.join(shared)).unwrap();
    }
    let page = dir.join("tour.md");
    std::fs::write(&page, tour).unwrap();
    let commands = shown_commands(&page);
    assert!(commands.len() >= 5, "{commands:?}");
    for args in commands {
        let o = Command::new(clothbench_bin()).args(&args).current_dir(&dir).output().unwrap();
        // dress exits 6 when the garment does not dress in the tour's short wait: a verdict, not a failure.
        let ok = o.status.code() == Some(0) || (args[0] == "dress" && o.status.code() == Some(6));
        assert!(ok, "clothbench {}: {:?}\n{}", args.join(" "), o.status.code(), String::from_utf8_lossy(&o.stderr));
    }
    assert!(dir.join("human-occlusion.rrd").is_file() && dir.join("human-occlusion.svg").is_file() && dir.join("skirt.obj").is_file());
    assert!(dir.join("stability/results.csv").is_file() && dir.join("bench").is_dir());
    let _ = std::fs::remove_dir_all(&dir);
}
