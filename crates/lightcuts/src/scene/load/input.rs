//! Reading an input file whole, refusing what is not a regular file: a FIFO
//! would block the load forever and a device such as `/dev/zero` never ends,
//! so scene, mesh, material, texture and buffer files are checked with
//! `stat` before they are opened.

use std::io;
use std::path::Path;

/// The contents of the regular file `path`; an [`io::ErrorKind::InvalidInput`]
/// error for a FIFO, socket, device or directory.
pub(crate) fn read(path: &Path) -> io::Result<Vec<u8>> {
    check_regular(path)?;
    std::fs::read(path)
}

/// [`read`] as UTF-8 text.
pub(crate) fn read_to_string(path: &Path) -> io::Result<String> {
    check_regular(path)?;
    std::fs::read_to_string(path)
}

/// An error unless `path` (followed through links) is a regular file.
pub(crate) fn check_regular(path: &Path) -> io::Result<()> {
    let ty = std::fs::metadata(path)?.file_type();
    if ty.is_file() {
        return Ok(());
    }
    let what = if ty.is_dir() {
        "a directory"
    } else {
        kind_of_special(&ty)
    };
    Err(io::Error::new(
        io::ErrorKind::InvalidInput,
        format!("not a regular file ({what}); scene inputs must be regular files"),
    ))
}

#[cfg(unix)]
fn kind_of_special(ty: &std::fs::FileType) -> &'static str {
    use std::os::unix::fs::FileTypeExt;
    if ty.is_fifo() {
        "a FIFO"
    } else if ty.is_char_device() {
        "a character device"
    } else if ty.is_block_device() {
        "a block device"
    } else if ty.is_socket() {
        "a socket"
    } else {
        "a special file"
    }
}

#[cfg(not(unix))]
fn kind_of_special(_: &std::fs::FileType) -> &'static str {
    "a special file"
}
