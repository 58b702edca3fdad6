//! Scene settings by dotted path (`clothbench run SCENE --set
//! collision.map_resolution=256`, a sweep's axes). They are applied to the
//! scene's text, so the effective scene is what validates (every check a
//! scene file gets, with the same messages) and what recordings carry.

use toml_edit::{DocumentMut, Item, Table, TableLike, Value};

/// One setting: a dotted path into the scene (`cloth.0.stretch` is the
/// first `[[cloth]]`'s stretch) and its TOML value.
#[derive(Debug, Clone)]
pub struct Setting {
    pub path: String,
    pub value: Value,
}

impl Setting {
    /// `PATH=VALUE`, VALUE in TOML (`256`, `0.5`, `true`, `"walk"`,
    /// `[0, 0, 1]`); a VALUE that is not TOML is taken as a string (`named_pose=t_pose`).
    pub fn parse(arg: &str) -> Result<Self, String> {
        let (path, text) = arg.split_once('=').ok_or_else(|| format!("--set {arg}: expected PATH=VALUE (e.g. collision.map_resolution=256)"))?;
        let path = path.trim();
        if path.is_empty() || path.split('.').any(str::is_empty) {
            return Err(format!("--set {arg}: expected a dotted path such as simulation.dt or cloth.0.stretch before the `=`"));
        }
        let value = text.trim().parse::<Value>().unwrap_or_else(|_| Value::from(text.trim()));
        Ok(Self { path: path.into(), value })
    }

    /// A setting from a value of a TOML document (a sweep's axis).
    pub fn of(path: &str, value: &toml::Value) -> Result<Self, String> {
        let text = toml::Value::to_string(value);
        let value = text.parse::<Value>().map_err(|e| format!("{path}: {value} is not a TOML value: {e}"))?;
        Ok(Self { path: path.into(), value })
    }
}

impl std::fmt::Display for Setting {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}={}", self.path, self.value.to_string().trim())
    }
}

/// The scene text with `settings` applied in order (tables made where a
/// path names one the text lacks). Whether the result is a scene is for
/// the scene's own checks to say; a path through something that is not a
/// table or a list, or past a list's end, is refused here.
pub fn apply(text: &str, settings: &[Setting]) -> Result<String, String> {
    let mut doc: DocumentMut = text.parse().map_err(|e| format!("the scene is not TOML: {e}"))?;
    for s in settings {
        let keys: Vec<&str> = s.path.split('.').collect();
        set_in_table(doc.as_table_mut(), &keys, s.value.clone(), &s.path)?;
    }
    Ok(doc.to_string())
}

fn set_in_table(t: &mut dyn TableLike, keys: &[&str], value: Value, path: &str) -> Result<(), String> {
    let Some((key, rest)) = keys.split_first() else { return Err(format!("{path}: an empty path")) };
    if key.parse::<usize>().is_ok() {
        return Err(format!("{path}: `{key}` indexes a table (a list index needs a list before it)"));
    }
    if rest.is_empty() {
        t.insert(key, Item::Value(value.decorated(" ", "")));
        return Ok(());
    }
    if t.get(key).is_none() {
        let mut new = Table::new();
        new.set_implicit(true);
        t.insert(key, Item::Table(new));
    }
    let item = t.get_mut(key).expect("just inserted");
    set_in_item(item, rest, value, path)
}

fn set_in_item(item: &mut Item, keys: &[&str], value: Value, path: &str) -> Result<(), String> {
    let Some((key, rest)) = keys.split_first() else { return Err(format!("{path}: an empty path")) };
    let Ok(i) = key.parse::<usize>() else {
        let t = item.as_table_like_mut().ok_or_else(|| format!("{path}: `{key}` is inside a value that is not a table"))?;
        return set_in_table(t, keys, value, path);
    };
    if let Some(tables) = item.as_array_of_tables_mut() {
        let n = tables.len();
        let t = tables.get_mut(i).ok_or_else(|| format!("{path}: index {i} is past the list's end ({n} entries)"))?;
        if rest.is_empty() {
            return Err(format!("{path}: names a whole table; set its fields (e.g. {path}.stretch)"));
        }
        return set_in_table(t, rest, value, path);
    }
    let a = item.as_array_mut().ok_or_else(|| format!("{path}: index {i} into a value that is not a list"))?;
    if !rest.is_empty() {
        return Err(format!("{path}: a list element's fields cannot be set"));
    }
    if i >= a.len() {
        return Err(format!("{path}: index {i} is past the list's end ({} entries)", a.len()));
    }
    a.replace(i, value);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_setting_reaches_tables_lists_of_tables_and_list_elements() {
        let text = "[simulation]\ndt = 0.001\n\n[[cloth]]\nstretch = 10.0\n\n[[cloth]]\nstretch = 20.0\n\n[body]\ncenter = [0.0, 0.0, 0.0]\n";
        let set = |args: &[&str]| apply(text, &args.iter().map(|a| Setting::parse(a).unwrap()).collect::<Vec<_>>());
        let out: toml::Value =
            toml::from_str(&set(&["simulation.dt=0.002", "cloth.1.stretch=5", "body.center.1=0.5", "collision.map_resolution=256"]).unwrap()).unwrap();
        assert_eq!(out["simulation"]["dt"].as_float(), Some(0.002));
        assert_eq!(out["cloth"][0]["stretch"].as_float(), Some(10.0));
        assert_eq!(out["cloth"][1]["stretch"].as_integer(), Some(5));
        assert_eq!(out["body"]["center"][1].as_float(), Some(0.5));
        assert_eq!(out["collision"]["map_resolution"].as_integer(), Some(256));
        assert!(set(&["cloth.2.stretch=1"]).unwrap_err().contains("past the list's end (2 entries)"));
        assert!(set(&["simulation.dt.x=1"]).unwrap_err().contains("not a table"));
        assert!(set(&["cloth.0=1"]).unwrap_err().contains("whole table"));
    }

    #[test]
    fn a_value_that_is_not_toml_is_a_string() {
        assert_eq!(Setting::parse("body.named_pose=t_pose").unwrap().value.as_str(), Some("t_pose"));
        assert_eq!(Setting::parse("body.named_pose=\"a\"").unwrap().value.as_str(), Some("a"));
        assert!(Setting::parse("no-equals").is_err());
        assert!(Setting::parse("a..b=1").is_err());
    }
}
