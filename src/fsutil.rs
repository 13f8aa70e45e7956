//! File-system helpers shared by every writer.

use std::io::Write;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};

/// Writes `data` to `path` through a temporary file in the same folder and a rename, so a
/// crash never leaves a half-written file under the final name.
pub fn write_atomic(path: &Path, data: &[u8]) -> std::io::Result<()> {
    write_atomic_with(path, data, || Ok(()))
}

/// [`write_atomic`], calling `before_rename` once the data are on disk under the temporary
/// name and before they take the final one (a checkpoint moves its predecessor aside there).
/// The temporary name is unique to the process and the call, so that two writers of one
/// path (two runs sharing a specimen cache) never write into each other's file; the last
/// rename wins, whole.
pub fn write_atomic_with(
    path: &Path,
    data: &[u8],
    before_rename: impl FnOnce() -> std::io::Result<()>,
) -> std::io::Result<()> {
    static CALLS: AtomicU64 = AtomicU64::new(0);
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty());
    let name = path.file_name().ok_or_else(|| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            format!("{} is not a file path", path.display()),
        )
    })?;
    let tmp_name = format!(
        ".{}.{}.{}.tmp",
        name.to_string_lossy(),
        std::process::id(),
        CALLS.fetch_add(1, Ordering::Relaxed)
    );
    let tmp = dir.map_or_else(|| Path::new(&tmp_name).to_path_buf(), |d| d.join(&tmp_name));
    let written = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(data)?;
        f.sync_all()?;
        before_rename()?;
        std::fs::rename(&tmp, path)?;
        // The rename itself is durable once the folder is synced; best effort, as some
        // file systems refuse to sync a folder.
        if let Ok(d) = std::fs::File::open(dir.unwrap_or(Path::new("."))) {
            let _ = d.sync_all();
        }
        Ok(())
    })();
    if written.is_err() {
        // A full disk or a failed rename must not leave the temporary file behind.
        let _ = std::fs::remove_file(&tmp);
    }
    written
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A write that fails (here: the final name is a folder, so the rename fails) leaves
    /// neither the temporary file nor a changed target.
    #[test]
    fn a_failed_write_leaves_no_temporary_file() {
        let dir = std::env::temp_dir().join(format!("sanding-fsutil-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let target = dir.join("out.csv");
        std::fs::create_dir_all(target.join("inside")).unwrap();
        assert!(write_atomic(&target, b"data").is_err());
        let left: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(left, ["out.csv"], "only the folder in the way is left");
        assert!(target.join("inside").is_dir());
        write_atomic(&dir.join("ok.csv"), b"data").unwrap();
        assert_eq!(std::fs::read(dir.join("ok.csv")).unwrap(), b"data");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
