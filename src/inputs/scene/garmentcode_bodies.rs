//! GarmentCode's own bodies (bodies/garmentcode, MIT): static OBJ meshes in
//! metres, y up, feet at 0, named by their file stem, each with its
//! measurement YAML (cm), of which the waist's height places the older
//! Garment-Pattern-Generator patterns (their frame's origin is at the waist).

use std::path::PathBuf;

/// The shipped GarmentCode bodies' folder, relative to the project root.
pub const FOLDER: &str = "bodies/garmentcode";

/// The body a scene names when it names none.
pub const DEFAULT_NAME: &str = "mean_all";

/// A shipped GarmentCode body.
#[derive(Debug, Clone, PartialEq)]
pub struct GarmentCodeBody {
    pub name: String,
    pub obj: PathBuf,
    /// Height of the waist above the feet, m (GarmentCode's `_waist_level`:
    /// height − head_l − waist_line).
    pub waist_level: f64,
}

/// The names of the shipped bodies, sorted.
pub fn shipped_names() -> Vec<String> {
    let dir = super::project_root().join(FOLDER);
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .map(|d| {
            d.filter_map(|e| e.ok())
                .map(|e| e.path())
                .filter(|p| p.extension().is_some_and(|x| x == "obj") && p.with_extension("yaml").is_file())
                .filter_map(|p| p.file_stem().map(|s| s.to_string_lossy().into_owned()))
                .collect()
        })
        .unwrap_or_default();
    names.sort();
    names
}

/// The shipped body `name`; the error lists the shipped names.
pub fn find(name: &str) -> Result<GarmentCodeBody, String> {
    let names = shipped_names();
    if !names.iter().any(|n| n == name) {
        return Err(format!("no GarmentCode body named {name:?} (shipped in {FOLDER}: {})", names.join(", ")));
    }
    let dir = super::project_root().join(FOLDER);
    let yaml_path = dir.join(format!("{name}.yaml"));
    let text = std::fs::read_to_string(&yaml_path).map_err(|e| format!("{}: cannot read: {e}", yaml_path.display()))?;
    let waist_level = waist_level_cm(&text).map_err(|e| format!("{}: {e}", yaml_path.display()))? / 100.0;
    Ok(GarmentCodeBody { name: name.to_string(), obj: dir.join(format!("{name}.obj")), waist_level })
}

/// GarmentCode's `_waist_level` (cm) from a measurement file's `body:` map
/// of `key: number` lines (the shipped files' whole syntax).
fn waist_level_cm(text: &str) -> Result<f64, String> {
    let value = |key: &str| -> Result<f64, String> {
        text.lines()
            .filter_map(|l| l.trim().split_once(':'))
            .find(|(k, _)| k.trim() == key)
            .ok_or_else(|| format!("body.{key}: missing (expected a measurement in cm)"))
            .and_then(|(_, v)| v.trim().parse::<f64>().map_err(|_| format!("body.{key}: expected a number in cm, got {:?}", v.trim())))
    };
    Ok(value("height")? - value("head_l")? - value("waist_line")?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_all_waist_is_where_garmentcode_puts_it() {
        let b = find("mean_all").unwrap();
        // 171.99 - 26.3262 - 36.8913 cm.
        assert!((b.waist_level - 1.087725).abs() < 1e-6, "{}", b.waist_level);
        assert!(b.obj.is_file());
    }

    #[test]
    fn every_garmentcode_body_ships_and_no_smpl_one_does() {
        assert_eq!(shipped_names(), ["mean_all", "mean_all_apart", "mean_all_tpose", "mean_female", "mean_male"]);
    }

    #[test]
    fn an_unknown_name_lists_the_shipped_ones() {
        let e = find("mean_al").unwrap_err();
        assert!(e.contains("\"mean_al\"") && e.contains("mean_all, mean_all_apart, mean_all_tpose, mean_female, mean_male"), "{e}");
    }

    #[test]
    fn a_measurement_missing_is_named() {
        let e = waist_level_cm("body:\n  height: 170\n  head_l: 25\n").unwrap_err();
        assert!(e.contains("body.waist_line"), "{e}");
    }
}
