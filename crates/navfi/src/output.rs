//! Writing files so that a crash or a kill never leaves one half-written.

use crate::exit::input;
use std::io::Write;
use std::path::Path;

/// Refuses (exit 2), before any work, an output file that cannot be written (a folder, a
/// folder that does not exist, one navfi may not write into: found by making and removing a
/// temporary file there), then as [`refuse_overwriting_inputs`]: a command never finds at its
/// end that it cannot write.
pub fn check_output_file(
    option: &str,
    output: &Path,
    inputs: &[(&str, &Path)],
) -> anyhow::Result<()> {
    if output.is_dir() {
        return Err(input(format!(
            "{option} {}: that is a folder; give a file path",
            output.display()
        )));
    }
    let folder = output
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    if !folder.is_dir() {
        return Err(input(format!(
            "{option} {}: the folder {} does not exist; make it first (mkdir -p {})",
            output.display(),
            folder.display(),
            folder.display()
        )));
    }
    match navfi_lab::files::new_temporary(output) {
        Ok((temporary, file)) => {
            drop(file);
            let _ = std::fs::remove_file(temporary);
        }
        Err(e) => {
            return Err(input(format!(
                "{option} {}: navfi cannot write into {} ({e})",
                output.display(),
                folder.display()
            )));
        }
    }
    refuse_overwriting_inputs(option, output, inputs)
}

/// Refuses (exit 2) an output path that is one of the command's inputs, or one of a store's
/// `-wal` / `-shm` companions, by identity (device and inode: hard links, symbolic links and
/// `..` included): a command never overwrites what it reads. `output` names the option
/// (`-o`, `--store`), each input its option and path. A store, which a finished run may only
/// read, is checked with this alone; a file a command writes with [`check_output_file`].
pub fn refuse_overwriting_inputs(
    option: &str,
    output: &Path,
    inputs: &[(&str, &Path)],
) -> anyhow::Result<()> {
    for &(input_option, path) in inputs {
        if navfi_lab::files::store_files(path)
            .iter()
            .any(|p| navfi_lab::files::same_file(output, p))
        {
            return Err(input(format!(
                "{option} {}: that is the {input_option} file this command reads; write elsewhere",
                output.display()
            )));
        }
    }
    Ok(())
}

/// Refuses (exit 2) an output folder that is, or holds under any name, one of the inputs
/// (see `navfi_lab::files::check_folder_holds_no_input`).
pub fn refuse_folder_holding_inputs(
    option: &str,
    directory: &Path,
    inputs: &[(&str, &Path)],
) -> anyhow::Result<()> {
    navfi_lab::files::check_folder_holds_no_input(option, directory, inputs)
        .map_err(|e| input(e.to_string()))
}

/// Writes `bytes` through a new temporary file beside `path`, synced and renamed over it
/// (see `navfi_lab::files::write_atomically`).
pub fn write_atomically(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    navfi_lab::files::write_atomically(path, bytes)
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
