//! The scene file's key reference, generated from the scene's own types
//! (their JSON schema, doc comments included): `clothbench scene-keys`
//! prints it, and docs/guide/scene-keys.md holds it, checked in CI against
//! this so it cannot drift from the parser.

use serde_json::Value;

/// One key: its dotted path (array tables as `cloth[]`), what it takes, and its doc's first paragraph.
#[derive(Debug, Clone, PartialEq)]
pub struct Key {
    pub path: String,
    pub kind: String,
    pub doc: String,
}

/// Every key a scene file takes, in the order the types declare them.
pub fn keys() -> Vec<Key> {
    let schema = serde_json::to_value(schemars::schema_for!(super::Scene)).expect("a schema serialises");
    let mut out = Vec::new();
    walk(&schema, &schema, "", &mut out, 0);
    out
}

/// The keys as a Markdown table.
pub fn markdown() -> String {
    let mut s = String::from("| key | takes | what it is |\n|---|---|---|\n");
    for k in keys() {
        let doc = if k.doc.is_empty() { "(see the guide's page on it)".to_string() } else { k.doc.replace('|', "\\|") };
        s += &format!("| `{}` | {} | {doc} |\n", k.path, k.kind);
    }
    s
}

fn resolve<'a>(root: &'a Value, v: &'a Value) -> &'a Value {
    match v.get("$ref").and_then(Value::as_str).and_then(|r| r.strip_prefix("#/$defs/")) {
        Some(name) => &root["$defs"][name],
        None => v,
    }
}

/// The schema a property holds, past Option's `anyOf [T, null]` and a `$ref`.
fn inner<'a>(root: &'a Value, v: &'a Value) -> &'a Value {
    let v = resolve(root, v);
    if let Some(Value::Array(any)) = v.get("anyOf") {
        if let Some(t) = any.iter().find(|x| x.get("type") != Some(&Value::String("null".into()))) {
            return resolve(root, t);
        }
    }
    v
}

fn walk(root: &Value, v: &Value, prefix: &str, out: &mut Vec<Key>, depth: usize) {
    let Some(Value::Object(props)) = inner(root, v).get("properties") else { return };
    for (name, p) in props {
        let path = if prefix.is_empty() { name.clone() } else { format!("{prefix}.{name}") };
        let t = inner(root, p);
        let item = (t.get("type") == Some(&Value::String("array".into()))).then(|| t.get("items").map(|i| inner(root, i))).flatten();
        let table = |s: &Value| s.get("properties").is_some();
        let doc = first_paragraph(p.get("description").or_else(|| t.get("description")).and_then(Value::as_str).unwrap_or(""));
        if depth < 4 && table(t) {
            out.push(Key { path: path.clone(), kind: "table".into(), doc });
            walk(root, t, &path, out, depth + 1);
        } else if let Some(i) = item.filter(|i| depth < 4 && table(i)) {
            out.push(Key { path: path.clone(), kind: "array of tables".into(), doc });
            walk(root, i, &format!("{path}[]"), out, depth + 1);
        } else {
            out.push(Key { path, kind: kind(root, t), doc });
        }
    }
}

/// What a leaf takes: its type, or its choices.
fn kind(root: &Value, t: &Value) -> String {
    let choices = |v: &Value| -> Option<Vec<String>> {
        if let Some(Value::Array(e)) = v.get("enum") {
            return Some(e.iter().filter_map(Value::as_str).map(|s| format!("`\"{s}\"`")).collect());
        }
        // Variants with docs are a oneOf, each a const or an enum of several.
        let one_of = v.get("oneOf").and_then(Value::as_array)?;
        let names = one_of.iter().flat_map(|o| match (o.get("const"), o.get("enum")) {
            (Some(c), _) => vec![c.clone()],
            (None, Some(Value::Array(e))) => e.clone(),
            _ => Vec::new(),
        });
        Some(names.filter_map(|n| n.as_str().map(|s| format!("`\"{s}\"`"))).collect())
    };
    if let Some(c) = choices(t).filter(|c| !c.is_empty()) {
        return c.join(", ");
    }
    match t.get("type") {
        Some(Value::String(s)) if s == "array" => match t.get("items").map(|i| inner(root, i)) {
            Some(i) => format!("array of {}", kind(root, i)),
            None => "array".into(),
        },
        Some(Value::String(s)) if s == "object" => "table".into(),
        Some(Value::String(s)) => s.clone(),
        Some(Value::Array(a)) => a.iter().filter_map(Value::as_str).filter(|s| *s != "null").collect::<Vec<_>>().join(" or "),
        _ => "value".into(),
    }
}

/// A doc comment's first paragraph on one line.
fn first_paragraph(doc: &str) -> String {
    doc.split("\n\n").next().unwrap_or("").split_whitespace().collect::<Vec<_>>().join(" ")
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_reference_names_the_keys_the_parser_takes() {
        let keys = super::keys();
        let has = |p: &str| keys.iter().any(|k| k.path == p);
        for p in ["simulation.dt", "collision.map_resolution", "cloth[].grid", "body.kind", "seam[].a", "garment[].garmentcode"] {
            assert!(has(p), "{p} missing from {:?}", keys.iter().map(|k| &k.path).collect::<Vec<_>>());
        }
        assert!(keys.iter().all(|k| !k.kind.is_empty()));
    }
}
