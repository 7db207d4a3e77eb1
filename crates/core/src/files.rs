//! Replacing a file safely: a temporary file beside the one replaced (through a symlink: beside
//! its target, so the link stays a link), written, given the mode and owner it must have,
//! synced, renamed over it, and the directory synced; on any error before the rename the
//! temporary file is removed, so nothing is left behind (a full disk included).

use std::fs::{self, File, OpenOptions};
use std::io::{self, Write};
use std::path::{Path, PathBuf};

/// Whose mode and owner the new file gets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Keep {
    /// Mode 0600 and our own user: a secret (a key file), which may not exist yet.
    Private,
    /// The mode and owner of the file replaced, which must exist and be writable: a file
    /// someone made read-only is refused, not replaced.
    Existing,
}

/// Replaces the contents of `path` with `bytes` atomically (see the module docs).
pub fn write_atomic(path: &Path, bytes: &[u8], keep: Keep) -> io::Result<()> {
    use std::os::unix::fs::{MetadataExt, OpenOptionsExt, PermissionsExt};
    let target = match (fs::canonicalize(path), keep) {
        (Ok(t), _) => t,
        (Err(e), Keep::Private) if e.kind() == io::ErrorKind::NotFound => path.to_path_buf(),
        (Err(e), _) => return Err(e),
    };
    let like = match keep {
        Keep::Private => None,
        Keep::Existing => {
            let meta = fs::metadata(&target)?;
            let mode = meta.permissions().mode() & 0o7777;
            if mode & 0o222 == 0 {
                return Err(io::Error::new(
                    io::ErrorKind::PermissionDenied,
                    format!("read-only file (mode {mode:o}), not replaced"),
                ));
            }
            Some((mode, meta.uid(), meta.gid()))
        }
    };
    let dir = target
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
        .to_path_buf();
    let tmp = temp_beside(&target)?;
    let _ = fs::remove_file(&tmp); // left over by a write that died
    let written = OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .open(&tmp)
        .and_then(|mut file| {
            file.write_all(bytes)?;
            if let Some((mode, uid, gid)) = like {
                std::os::unix::fs::fchown(&file, Some(uid), Some(gid))?;
                file.set_permissions(fs::Permissions::from_mode(mode))?;
            }
            file.sync_all()
        })
        .and_then(|()| fs::rename(&tmp, &target));
    if let Err(e) = written {
        let _ = fs::remove_file(&tmp);
        return Err(e);
    }
    // The rename itself survives a power cut only once the directory is synced.
    File::open(&dir)?.sync_all()
}

/// `.NAME.tmpPID` beside `target`.
fn temp_beside(target: &Path) -> io::Result<PathBuf> {
    let name = target
        .file_name()
        .ok_or_else(|| io::Error::new(io::ErrorKind::InvalidInput, "not a file name"))?;
    Ok(target.with_file_name(format!(
        ".{}.tmp{}",
        name.to_string_lossy(),
        std::process::id()
    )))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::PermissionsExt;

    fn scratch(tag: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("rovbridge-files-{tag}-{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        fs::create_dir_all(&dir).unwrap();
        dir
    }

    fn mode(p: &Path) -> u32 {
        fs::metadata(p).unwrap().permissions().mode() & 0o7777
    }

    #[test]
    fn an_existing_file_keeps_its_mode_and_a_symlink_stays_a_link() {
        let dir = scratch("keep");
        let real = dir.join("real.toml");
        fs::write(&real, "old").unwrap();
        fs::set_permissions(&real, fs::Permissions::from_mode(0o640)).unwrap();
        let link = dir.join("link.toml");
        std::os::unix::fs::symlink(&real, &link).unwrap();
        write_atomic(&link, b"new", Keep::Existing).unwrap();
        assert!(fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink());
        assert_eq!(fs::read_to_string(&real).unwrap(), "new");
        assert_eq!(mode(&real), 0o640);
        assert_eq!(
            fs::read_dir(&dir).unwrap().count(),
            2,
            "no temporary file left"
        );
        let _ = fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_read_only_file_is_refused_and_nothing_is_left_behind() {
        let dir = scratch("ro");
        let ro = dir.join("ro.toml");
        fs::write(&ro, "old").unwrap();
        fs::set_permissions(&ro, fs::Permissions::from_mode(0o444)).unwrap();
        let e = write_atomic(&ro, b"new", Keep::Existing).unwrap_err();
        assert!(e.to_string().contains("read-only"), "{e}");
        assert_eq!(fs::read_to_string(&ro).unwrap(), "old");
        assert_eq!(mode(&ro), 0o444);
        // A write that fails (the target a directory): no temporary file either.
        let sub = dir.join("sub");
        fs::create_dir(&sub).unwrap();
        assert!(write_atomic(&sub, b"x", Keep::Private).is_err());
        assert_eq!(fs::read_dir(&dir).unwrap().count(), 2);
        assert_eq!(fs::read_dir(&sub).unwrap().count(), 0);
        let _ = fs::remove_dir_all(&dir);
    }
}
