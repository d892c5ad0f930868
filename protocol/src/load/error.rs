//! Load errors: each names the file and, where there is one, the line and the
//! offending name, and lists the valid names.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    #[error("{}: cannot read: {source}", file.display())]
    Io {
        file: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}:{line}:{col}: {message}", file.display())]
    At {
        file: PathBuf,
        line: usize,
        col: usize,
        message: String,
    },
    #[error("{}: {message}", file.display())]
    File { file: PathBuf, message: String },
}

/// 1-based line and column of a byte offset.
pub(crate) fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let col = before.rfind('\n').map(|p| offset - p).unwrap_or(offset + 1);
    (line, col)
}

/// A file being loaded: its path and text, to turn spans into positions.
pub(crate) struct SourceFile {
    pub path: PathBuf,
    pub text: String,
}

impl SourceFile {
    pub fn err_at(&self, span: std::ops::Range<usize>, message: impl Into<String>) -> LoadError {
        let (line, col) = line_col(&self.text, span.start);
        LoadError::At {
            file: self.path.clone(),
            line,
            col,
            message: message.into(),
        }
    }

    pub fn err(&self, message: impl Into<String>) -> LoadError {
        LoadError::File {
            file: self.path.clone(),
            message: message.into(),
        }
    }

    pub fn parse<T: serde::de::DeserializeOwned>(&self) -> Result<T, LoadError> {
        toml::from_str(&self.text).map_err(|e| {
            let span = e.span().unwrap_or(0..0);
            self.err_at(span, e.message().to_string())
        })
    }
}
