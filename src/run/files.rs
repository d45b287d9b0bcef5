//! The writers every command uses, and the one rule they follow: **an output that exists is
//! never replaced unless the user passed `--force`** ([`refuse_existing`], [`write_new`],
//! [`refuse_nonempty_dir`]). Commands check every output they will write before they start
//! work, so a refused command has changed nothing.

use crate::{Error, WithPath};
use std::io::Write;
use std::path::Path;

/// Refuses an existing output `path` (file or directory) unless `force` is on.
pub fn refuse_existing(path: &Path, force: bool) -> Result<(), Error> {
    if path.exists() && !force {
        return Err(Error::Run(format!(
            "{} exists already; remove it or pass --force to replace it",
            path.display()
        )));
    }
    Ok(())
}

/// Refuses an output directory that already holds files unless `force` is on (an empty or
/// missing one is fine: it is where the files go).
pub fn refuse_nonempty_dir(dir: &Path, force: bool) -> Result<(), Error> {
    let holds_files = dir.is_dir() && std::fs::read_dir(dir).with_path(dir)?.next().is_some();
    if holds_files && !force {
        return Err(Error::Run(format!(
            "{} already holds files; choose another directory or pass --force to write over them",
            dir.display()
        )));
    }
    if dir.exists() && !dir.is_dir() {
        return Err(Error::Run(format!("{} is not a directory", dir.display())));
    }
    Ok(())
}

/// Writes `bytes` to `path` (creating its directory) unless it exists and `force` is off.
pub fn write_new(path: &Path, bytes: &[u8], force: bool) -> Result<(), Error> {
    refuse_existing(path, force)?;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        create_dir(dir)?;
    }
    write_file(path, bytes)
}

/// Writes `bytes` to `path`: a stage's own output, which it rewrites when it runs again.
/// Atomically: the bytes go to a temporary file beside it, renamed over `path` once
/// written, so a reader on a shared filesystem (another job of `dpl reproduce`, another
/// machine) sees the old file or the new one, never part of one.
pub fn write_file(path: &Path, bytes: &[u8]) -> Result<(), Error> {
    let tmp = temporary_beside(path);
    let written = std::fs::write(&tmp, bytes).and_then(|()| std::fs::rename(&tmp, path));
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written.with_path(path)
}

/// A name beside `path` that no other process writing `path` uses:
/// `.<name>.<host>.<pid>.tmp`.
pub fn temporary_beside(path: &Path) -> std::path::PathBuf {
    let name = path.file_name().unwrap_or_default().to_string_lossy();
    let host = crate::machine::hostname();
    path.with_file_name(format!(".{name}.{host}.{}.tmp", std::process::id()))
}

/// Writes `value` as pretty JSON to `path` (a stage's own output).
pub fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<(), Error> {
    write_file(path, serde_json::to_string_pretty(value)?.as_bytes())
}

/// Reads the JSON file `path` as a `T`, if there is one; a file that is not a `T` is an
/// error naming it as `what`.
pub fn read_json_if_exists<T: serde::de::DeserializeOwned>(
    path: &Path,
    what: &str,
) -> Result<Option<T>, Error> {
    let Ok(text) = std::fs::read_to_string(path) else {
        return Ok(None);
    };
    serde_json::from_str(&text)
        .map(Some)
        .map_err(|e| Error::Config {
            path: path.to_path_buf(),
            message: format!("not {what}: {e}"),
        })
}

/// Appends `line` and a newline to the existing file `path`.
pub fn append_line(path: &Path, line: &str) -> Result<(), Error> {
    let mut f = std::fs::OpenOptions::new()
        .append(true)
        .open(path)
        .with_path(path)?;
    writeln!(f, "{line}").with_path(path)
}

/// Creates `dir` and its parents.
pub fn create_dir(dir: &Path) -> Result<(), Error> {
    std::fs::create_dir_all(dir).with_path(dir)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn existing_outputs_are_kept_unless_forced() {
        let tmp = std::env::temp_dir().join(format!("dpl-files-{}", std::process::id()));
        let file = tmp.join("sub/report.json");
        write_new(&file, b"first", false).unwrap();
        let refused = write_new(&file, b"second", false).unwrap_err().to_string();
        assert!(refused.contains("--force"), "{refused}");
        assert_eq!(std::fs::read(&file).unwrap(), b"first");
        write_new(&file, b"second", true).unwrap();
        assert_eq!(std::fs::read(&file).unwrap(), b"second");
        let dir = tmp.join("sub");
        assert!(refuse_nonempty_dir(&dir, false).is_err());
        assert!(refuse_nonempty_dir(&dir, true).is_ok());
        assert!(refuse_nonempty_dir(&tmp.join("new"), false).is_ok());
        assert!(
            refuse_nonempty_dir(&file, true).is_err(),
            "a file is no directory"
        );
        std::fs::remove_dir_all(&tmp).unwrap();
    }
}
