//! Opening a file a user names, for reading: only a regular file, and never blocking, so a FIFO
//! or a device named `record.mcap` (or `scenario.toml`) gets an error at once instead of
//! holding `repair`, `plot` or the loader. The one opener for the record's files and the
//! scenario loader's.

use std::fs::File;
use std::io;
use std::path::Path;

/// Why a file was not opened.
#[derive(Debug, thiserror::Error)]
pub enum OpenError {
    #[error("not a regular file")]
    NotRegular,
    #[error("{0}")]
    Io(#[from] io::Error),
}

impl From<OpenError> for io::Error {
    fn from(e: OpenError) -> io::Error {
        match e {
            OpenError::NotRegular => io::Error::new(io::ErrorKind::InvalidInput, "not a regular file"),
            OpenError::Io(e) => e,
        }
    }
}

/// `path` opened for reading if it is a regular file: checked before the open (a socket cannot
/// be opened, and opening a device can have effects), opened without blocking, and checked
/// again on the open descriptor, in case the path was swapped in between.
pub fn open_regular(path: &Path) -> Result<File, OpenError> {
    use std::os::unix::fs::OpenOptionsExt;
    if !std::fs::metadata(path)?.is_file() {
        return Err(OpenError::NotRegular);
    }
    let file = std::fs::OpenOptions::new().read(true).custom_flags(libc::O_NONBLOCK | libc::O_NOCTTY).open(path)?;
    if !file.metadata()?.is_file() {
        return Err(OpenError::NotRegular);
    }
    Ok(file)
}

/// [`open_regular`] for the record's readers, whose errors are I/O errors.
pub(crate) fn open_record_file(path: &Path) -> io::Result<File> {
    Ok(open_regular(path)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fifos_and_devices_are_refused_at_once() {
        let dir = std::env::temp_dir().join(format!("cohort-record-open-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let fifo = dir.join("record.mcap");
        assert!(std::process::Command::new("mkfifo").arg(&fifo).status().unwrap().success());
        assert_eq!(open_record_file(&fifo).unwrap_err().kind(), io::ErrorKind::InvalidInput);
        assert!(matches!(open_regular(Path::new("/dev/zero")), Err(OpenError::NotRegular)));
        std::fs::remove_file(&fifo).unwrap();
        std::fs::write(&fifo, b"x").unwrap();
        assert!(open_regular(&fifo).is_ok());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
