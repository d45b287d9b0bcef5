//! Helpers shared by the dataset tests.

use std::path::Path;

/// Copies the directory tree `from` to `to` (a fresh copy to damage).
pub fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).expect("create the copy");
    for e in std::fs::read_dir(from).expect("list the directory") {
        let e = e.expect("read the directory");
        let target = to.join(e.file_name());
        if e.file_type().expect("file type").is_dir() {
            copy_dir(&e.path(), &target);
        } else {
            std::fs::copy(e.path(), target).expect("copy a file");
        }
    }
}
