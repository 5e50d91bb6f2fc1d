//! Opening a record file a user names: only a regular file, and never blocking, so a FIFO or a
//! device named `record.mcap` gets an error at once instead of holding `repair` or `plot`.

use std::fs::File;
use std::io;
use std::path::Path;

/// `path` opened for reading if it is a regular file (checked before the open and again on
/// the open descriptor, in case the path was swapped in between).
pub(crate) fn open_regular(path: &Path) -> io::Result<File> {
    use std::os::unix::fs::OpenOptionsExt;
    let not_regular = || io::Error::new(io::ErrorKind::InvalidInput, "not a regular file");
    if !std::fs::metadata(path)?.is_file() {
        return Err(not_regular());
    }
    let file = std::fs::OpenOptions::new().read(true).custom_flags(libc::O_NONBLOCK | libc::O_NOCTTY).open(path)?;
    if !file.metadata()?.is_file() {
        return Err(not_regular());
    }
    Ok(file)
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
        assert_eq!(open_regular(&fifo).unwrap_err().kind(), io::ErrorKind::InvalidInput);
        assert_eq!(open_regular(Path::new("/dev/zero")).unwrap_err().kind(), io::ErrorKind::InvalidInput);
        std::fs::remove_file(&fifo).unwrap();
        std::fs::write(&fifo, b"x").unwrap();
        assert!(open_regular(&fifo).is_ok());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
