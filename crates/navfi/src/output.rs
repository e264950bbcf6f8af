//! Writing files so that a crash or a kill never leaves one half-written.

use crate::exit::input;
use std::io::Write;
use std::path::Path;

/// Refuses (exit 2) an output path that is one of the command's inputs, or one of a store's
/// `-wal` / `-shm` companions: a command never overwrites what it reads. `output` names the
/// option (`-o`, `--store`), each input its option and path.
pub fn refuse_overwriting_inputs(
    option: &str,
    output: &Path,
    inputs: &[(&str, &Path)],
) -> anyhow::Result<()> {
    for &(input_option, path) in inputs {
        let companions = ["", "-wal", "-shm"].map(|suffix| {
            let mut name = path.as_os_str().to_owned();
            name.push(suffix);
            std::path::PathBuf::from(name)
        });
        if companions.iter().any(|p| same_file(output, p)) {
            return Err(input(format!(
                "{option} {}: that is the {input_option} file this command reads; write elsewhere",
                output.display()
            )));
        }
    }
    Ok(())
}

/// Whether two paths name one existing file (after links and `..` are resolved).
fn same_file(a: &Path, b: &Path) -> bool {
    match (std::fs::canonicalize(a), std::fs::canonicalize(b)) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    }
}

/// Writes `bytes` to a temporary file beside `path`, syncs it, and renames it over `path`.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let directory = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .and_then(|n| n.to_str())
        .unwrap_or("output");
    let temporary = directory.join(format!(".{name}.{}.tmp", std::process::id()));
    let result = (|| {
        let mut file = std::fs::File::create(&temporary)?;
        file.write_all(bytes)?;
        file.sync_all()?;
        std::fs::rename(&temporary, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&temporary);
    }
    result
}

/// Writes `bytes` to standard output; a reader that went away (`| head`) is not an error.
pub fn write_stdout(bytes: &[u8]) -> std::io::Result<()> {
    let mut out = std::io::stdout().lock();
    match out.write_all(bytes).and_then(|()| out.flush()) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        other => other,
    }
}

/// Writes an 8-bit RGB image (`width x height x 3` bytes, row major) as PNG, atomically.
pub fn write_png(path: &Path, width: u32, height: u32, rgb: &[u8]) -> std::io::Result<()> {
    write_atomically(path, &navfi_lab::top_view::png_bytes(width, height, rgb))
}
