//! Where in a scene file's text a field is: every message names file, line and field.

use super::SceneError;

pub(super) fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())].bytes().filter(|&b| b == b'\n').count() + 1
}

/// Finds the line of a field in the source text.
pub(super) struct Locator<'a> {
    pub(super) file: &'a str,
    pub(super) text: &'a str,
    pub(super) doc: Option<toml_edit::ImDocument<String>>,
}

#[derive(Clone, Copy)]
pub(super) enum Key<'a> {
    Name(&'a str),
    Index(usize),
}

impl Locator<'_> {
    pub(super) fn line(&self, path: &[Key]) -> Option<usize> {
        let doc = self.doc.as_ref()?;
        let mut item: &toml_edit::Item = doc.as_item();
        let mut best = None;
        for key in path {
            let next = match *key {
                Key::Name(n) => item.get(n),
                Key::Index(i) => item.get(i),
            };
            match next {
                Some(n) => {
                    item = n;
                    let span = match n {
                        toml_edit::Item::Value(v) => v.span(),
                        toml_edit::Item::Table(t) => t.span(),
                        toml_edit::Item::ArrayOfTables(a) => a.span(),
                        toml_edit::Item::None => None,
                    };
                    if let Some(s) = span {
                        best = Some(line_of(self.text, s.start));
                    }
                }
                None => break,
            }
        }
        best
    }

    pub(super) fn error(&self, path: &[Key], message: impl Into<String>) -> SceneError {
        let field = path
            .iter()
            .map(|k| match k {
                Key::Name(n) => format!(".{n}"),
                Key::Index(i) => format!("[{i}]"),
            })
            .collect::<String>()
            .trim_start_matches('.')
            .to_string();
        SceneError { file: self.file.to_string(), line: self.line(path), field, message: message.into() }
    }
}
