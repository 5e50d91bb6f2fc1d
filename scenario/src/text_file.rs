//! Reading a text file a user names, bounded: only a regular file (opened as the record's
//! files are, [`cohort_record::open_regular`]: never blocking, never a device), at most a
//! given size, as UTF-8, so no path can block the reader or fill memory.

use std::io::Read;
use std::path::Path;

/// Why a file was not read (the caller names the file).
#[derive(Debug, thiserror::Error)]
pub enum TextFileError {
    #[error("{0}")]
    Io(#[from] std::io::Error),
    #[error("not a regular file")]
    NotRegular,
    #[error("{size} bytes: at most {max} are read")]
    TooLarge { size: u64, max: u64 },
    /// A file whose size says less than it holds (`/proc`'s, or one growing as it is read).
    #[error("more than {max} bytes: at most {max} are read")]
    LongerThan { max: u64 },
    #[error("not UTF-8 text")]
    NotUtf8,
}

/// The text of `path`, a regular file of at most `max` bytes.
pub fn read_text(path: &Path, max: u64) -> Result<String, TextFileError> {
    let file = cohort_record::open_regular(path).map_err(|e| match e {
        cohort_record::OpenError::NotRegular => TextFileError::NotRegular,
        cohort_record::OpenError::Io(e) => TextFileError::Io(e),
    })?;
    let meta = file.metadata()?;
    if meta.len() > max {
        return Err(TextFileError::TooLarge { size: meta.len(), max });
    }
    // Read no more than the cap, even if the file grows (or, like /proc's, says 0 bytes).
    let mut bytes = Vec::new();
    file.take(max + 1).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > max {
        return Err(TextFileError::LongerThan { max });
    }
    String::from_utf8(bytes).map_err(|_| TextFileError::NotUtf8)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn special_large_and_binary_files_are_refused_at_once() {
        let dir = std::env::temp_dir().join(format!("cohort-text-file-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let fifo = dir.join("fifo");
        assert!(std::process::Command::new("mkfifo").arg(&fifo).status().unwrap().success());
        assert!(matches!(read_text(&fifo, 10), Err(TextFileError::NotRegular)));
        assert!(matches!(read_text(Path::new("/dev/zero"), 10), Err(TextFileError::NotRegular)));
        let socket = dir.join("socket");
        let _listener = std::os::unix::net::UnixListener::bind(&socket).unwrap();
        assert!(matches!(read_text(&socket, 10), Err(TextFileError::NotRegular)));
        // /proc's files say 0 bytes and hold more.
        assert!(matches!(read_text(Path::new("/proc/self/maps"), 10), Err(TextFileError::LongerThan { max: 10 })));
        let bin = dir.join("bin");
        std::fs::write(&bin, [0xff, 0xfe]).unwrap();
        assert!(matches!(read_text(&bin, 10), Err(TextFileError::NotUtf8)));
        std::fs::write(&bin, "a = 1\n").unwrap();
        assert_eq!(read_text(&bin, 10).unwrap(), "a = 1\n");
        assert!(matches!(read_text(&bin, 3), Err(TextFileError::TooLarge { size: 6, max: 3 })));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
