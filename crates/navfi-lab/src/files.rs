//! Files as the commands write them: never into one of their own inputs, never half there.
//!
//! Inputs are compared by identity (device and inode), not by path, so a hard link, a
//! symbolic link or a `..` that names an input is seen for what it is. Outputs go to a
//! temporary file made new (never an existing file opened for writing, which would change
//! whatever file that name was), synced, then renamed over the output's name.

use crate::error::{Error, Result};
use std::io::Write;
use std::path::{Path, PathBuf};

/// A file's identity: its device and inode (on other systems, its canonical path).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FileId(Identity);

#[derive(Debug, Clone, PartialEq, Eq)]
enum Identity {
    #[cfg(unix)]
    Inode(u64, u64),
    #[cfg_attr(unix, allow(dead_code))]
    Path(PathBuf),
}

impl FileId {
    /// The identity of the file `path` names (links followed); `None` if there is none.
    pub fn of(path: &Path) -> Option<Self> {
        #[cfg(unix)]
        {
            use std::os::unix::fs::MetadataExt;
            let metadata = std::fs::metadata(path).ok()?;
            Some(Self(Identity::Inode(metadata.dev(), metadata.ino())))
        }
        #[cfg(not(unix))]
        {
            std::fs::canonicalize(path)
                .ok()
                .map(|p| Self(Identity::Path(p)))
        }
    }
}

/// Whether `a` and `b` name one existing file.
pub fn same_file(a: &Path, b: &Path) -> bool {
    match (FileId::of(a), FileId::of(b)) {
        (Some(a), Some(b)) => a == b,
        _ => false,
    }
}

/// A store's files: the store and SQLite's `-wal` and `-shm` companions beside it.
pub fn store_files(store: &Path) -> [PathBuf; 3] {
    ["", "-wal", "-shm"].map(|suffix| {
        let mut name = store.as_os_str().to_owned();
        name.push(suffix);
        PathBuf::from(name)
    })
}

/// [`Error::Usage`] if the folder `directory`, which a command is about to write files
/// into, holds one of `inputs` (a name for the error, a path) under any name, or is one:
/// whatever the command writes there could replace it; or if it is a file, not a folder. A
/// folder that does not exist yet holds nothing.
pub fn check_folder_holds_no_input(
    option: &str,
    directory: &Path,
    inputs: &[(&str, &Path)],
) -> Result<()> {
    let wanted: Vec<(&str, &Path, FileId)> = inputs
        .iter()
        .filter_map(|&(name, path)| FileId::of(path).map(|id| (name, path, id)))
        .collect();
    let refuse = |name: &str, path: &Path| {
        Error::Usage(format!(
            "{option} {}: the {name} {} is {}; write elsewhere, so that no output can replace it",
            directory.display(),
            path.display(),
            if same_file(directory, path) {
                "that path itself".to_string()
            } else {
                "in that folder".to_string()
            }
        ))
    };
    if let Some(&(name, path, _)) =
        FileId::of(directory).and_then(|id| wanted.iter().find(|(_, _, input)| *input == id))
    {
        return Err(refuse(name, path));
    }
    if directory.exists() && !directory.is_dir() {
        return Err(Error::Usage(format!(
            "{option} {}: that is a file, not a folder; give a folder to write into (made if missing)",
            directory.display()
        )));
    }
    let Ok(entries) = std::fs::read_dir(directory) else {
        return Ok(());
    };
    for entry in entries.flatten() {
        if let Some(id) = FileId::of(&entry.path())
            && let Some(&(name, path, _)) = wanted.iter().find(|(_, _, input)| *input == id)
        {
            return Err(refuse(name, path));
        }
    }
    Ok(())
}

/// Writes `bytes` to a new temporary file beside `path`, syncs it, and renames it over
/// `path`: a crash leaves the old file or the new one, never a part, and no existing file
/// but `path`'s directory entry is touched.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let (temporary, mut file) = new_temporary(path)?;
    let result = (|| {
        file.write_all(bytes)?;
        file.sync_all()?;
        drop(file);
        std::fs::rename(&temporary, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&temporary);
    }
    result
}

/// A temporary file beside `path` made new (`create_new`: an existing file is never opened),
/// named after `path` with the process and a counter, ending in `path`'s extension (so a
/// writer that reads the extension, as the plotting library does, still knows the kind).
pub fn new_temporary(path: &Path) -> std::io::Result<(PathBuf, std::fs::File)> {
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let directory = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "output".into());
    let extension = path
        .extension()
        .map(|e| format!(".{}", e.to_string_lossy()))
        .unwrap_or_default();
    loop {
        let temporary = directory.join(format!(
            ".{name}.{}-{}.tmp{extension}",
            std::process::id(),
            COUNTER.fetch_add(1, Ordering::Relaxed)
        ));
        match std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&temporary)
        {
            Ok(file) => return Ok((temporary, file)),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(e),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_hard_link_a_symbolic_link_and_dot_dot_are_the_same_file() {
        let dir = tempfile::tempdir().unwrap();
        let store = dir.path().join("s.sqlite");
        std::fs::write(&store, b"store").unwrap();
        let report = dir.path().join("report");
        std::fs::create_dir(&report).unwrap();
        std::fs::hard_link(&store, report.join("index.html")).unwrap();
        assert!(same_file(&store, &report.join("index.html")));
        assert!(same_file(&store, &report.join("..").join("s.sqlite")));
        let error = check_folder_holds_no_input("-o", &report, &[("store", &store)]).unwrap_err();
        assert!(error.to_string().contains("in that folder"), "{error}");
        let linked = dir.path().join("linked");
        std::fs::create_dir(&linked).unwrap();
        std::os::unix::fs::symlink(&store, linked.join("a.svg")).unwrap();
        assert!(check_folder_holds_no_input("-o", &linked, &[("store", &store)]).is_err());
        assert!(check_folder_holds_no_input("-o", &store, &[("store", &store)]).is_err());
        let clean = dir.path().join("clean");
        assert!(check_folder_holds_no_input("-o", &clean, &[("store", &store)]).is_ok());
        std::fs::create_dir(&clean).unwrap();
        std::fs::write(clean.join("index.html"), b"old").unwrap();
        assert!(check_folder_holds_no_input("-o", &clean, &[("store", &store)]).is_ok());
    }

    #[test]
    fn writing_never_opens_an_existing_file_but_replaces_the_name() {
        let dir = tempfile::tempdir().unwrap();
        let input = dir.path().join("input");
        std::fs::write(&input, b"input").unwrap();
        let out = dir.path().join("out.html");
        // A link where the old temporary name was: the input stays as it is.
        std::fs::hard_link(&input, dir.path().join("out.html.tmp")).unwrap();
        write_atomically(&out, b"new").unwrap();
        assert_eq!(std::fs::read(&out).unwrap(), b"new");
        assert_eq!(std::fs::read(&input).unwrap(), b"input");
        let (temporary, _) = new_temporary(&out).unwrap();
        assert_eq!(temporary.extension().unwrap(), "html");
    }
}
