//! Resolution of mesh URIs: `package://NAME/rest`, `file://`, absolute and relative paths.

use std::path::{Path, PathBuf};

/// The directories searched for ROS packages named in `package://NAME/...` URIs.
///
/// A directory on the path matches package `NAME` when it *is* the package (its last
/// component is `NAME`, or it holds a `package.xml` declaring `<name>NAME</name>`), or when
/// it holds a subdirectory that is the package, up to [`PackagePath::MAX_DEPTH`] levels
/// down (the way `ROS_PACKAGE_PATH` entries are workspaces holding packages).
///
/// ```
/// use dpl_robots::PackagePath;
/// let path = PackagePath::new(vec!["/opt/ws/src".into()]);
/// assert_eq!(path.dirs().len(), 1);
/// ```
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct PackagePath {
    dirs: Vec<PathBuf>,
}

impl PackagePath {
    /// How deep below a search directory packages are looked for.
    pub const MAX_DEPTH: usize = 4;

    /// A search path of explicit directories.
    pub fn new(dirs: Vec<PathBuf>) -> Self {
        Self { dirs }
    }

    /// Explicit directories first, then the entries of `ROS_PACKAGE_PATH` (`:`-separated).
    pub fn with_env(mut dirs: Vec<PathBuf>) -> Self {
        if let Some(env) = std::env::var_os("ROS_PACKAGE_PATH") {
            dirs.extend(std::env::split_paths(&env).filter(|p| !p.as_os_str().is_empty()));
        }
        Self { dirs }
    }

    /// The directories, in search order.
    pub fn dirs(&self) -> &[PathBuf] {
        &self.dirs
    }

    /// The root directory of package `name`, if found.
    pub fn find_package(&self, name: &str) -> Option<PathBuf> {
        self.dirs
            .iter()
            .find_map(|dir| find_in(dir, name, Self::MAX_DEPTH))
    }
}

fn is_package(dir: &Path, name: &str) -> bool {
    if dir.file_name().is_some_and(|n| n == name) {
        return true;
    }
    std::fs::read_to_string(dir.join("package.xml"))
        .map(|xml| declared_name(&xml).is_some_and(|n| n == name))
        .unwrap_or(false)
}

fn declared_name(package_xml: &str) -> Option<&str> {
    let start = package_xml.find("<name>")? + "<name>".len();
    let end = package_xml[start..].find("</name>")? + start;
    Some(package_xml[start..end].trim())
}

fn find_in(dir: &Path, name: &str, depth: usize) -> Option<PathBuf> {
    if !dir.is_dir() {
        return None;
    }
    if is_package(dir, name) {
        return Some(dir.to_path_buf());
    }
    if depth == 0 {
        return None;
    }
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_dir())
        .collect();
    // Deterministic order whatever the file system returns.
    entries.sort();
    entries.iter().find_map(|sub| find_in(sub, name, depth - 1))
}

/// How a mesh URI resolved.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum Resolved {
    /// A file path (that may or may not exist).
    Path(PathBuf),
    /// `package://NAME/...` with `NAME` not on the search path.
    PackageNotFound(String),
}

/// Resolves a mesh `filename` attribute of a URDF located in `base_dir`.
pub(crate) fn resolve_uri(uri: &str, base_dir: &Path, packages: &PackagePath) -> Resolved {
    if let Some(rest) = uri.strip_prefix("package://") {
        let (package, inner) = rest.split_once('/').unwrap_or((rest, ""));
        return match packages.find_package(package) {
            Some(root) => Resolved::Path(root.join(inner)),
            None => Resolved::PackageNotFound(package.to_string()),
        };
    }
    let path = uri.strip_prefix("file://").unwrap_or(uri);
    let path = Path::new(path);
    if path.is_absolute() {
        Resolved::Path(path.to_path_buf())
    } else {
        Resolved::Path(base_dir.join(path))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_packages_by_dir_name_and_by_manifest() {
        let tmp = tempfile::tempdir().unwrap();
        let ws = tmp.path().join("ws/src");
        std::fs::create_dir_all(ws.join("my_robot_description/meshes")).unwrap();
        std::fs::create_dir_all(ws.join("renamed_dir")).unwrap();
        std::fs::write(
            ws.join("renamed_dir/package.xml"),
            "<package><name> other_pkg </name></package>",
        )
        .unwrap();
        let path = PackagePath::new(vec![tmp.path().join("nowhere"), tmp.path().join("ws")]);
        assert_eq!(
            path.find_package("my_robot_description"),
            Some(ws.join("my_robot_description"))
        );
        assert_eq!(path.find_package("other_pkg"), Some(ws.join("renamed_dir")));
        assert_eq!(path.find_package("absent"), None);
        assert_eq!(
            resolve_uri(
                "package://my_robot_description/meshes/a.stl",
                Path::new("/x"),
                &path
            ),
            Resolved::Path(ws.join("my_robot_description/meshes/a.stl"))
        );
        assert_eq!(
            resolve_uri("package://absent/a.stl", Path::new("/x"), &path),
            Resolved::PackageNotFound("absent".into())
        );
        assert_eq!(
            resolve_uri("meshes/b.obj", Path::new("/base"), &path),
            Resolved::Path(PathBuf::from("/base/meshes/b.obj"))
        );
        assert_eq!(
            resolve_uri("file:///abs/c.dae", Path::new("/base"), &path),
            Resolved::Path(PathBuf::from("/abs/c.dae"))
        );
    }
}
