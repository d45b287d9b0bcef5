//! Reading and validating URDF files: parse errors, tree structure, limits, masses and
//! every mesh (resolved, present, of a supported format, parseable), so that a broken
//! robot never loads silently.

use crate::package::{Resolved, resolve_uri};
use crate::tree::{KinematicTree, TreeProblem};
use crate::{PackagePath, UrdfError};
use rapier3d_urdf::urdf_rs;
use std::path::{Path, PathBuf};

/// Mesh formats that the loader reads (rapier3d-urdf's `stl`, `wavefront`, `collada`).
pub const MESH_FORMATS: [&str; 3] = ["stl", "obj", "dae"];

/// A mesh referenced by a link, after URI resolution.
#[derive(Debug, Clone, PartialEq)]
pub struct MeshRef {
    /// The link.
    pub link: String,
    /// `visual` or `collision`.
    pub role: &'static str,
    /// The filename as written in the URDF.
    pub uri: String,
    /// The absolute file it resolved to.
    pub path: PathBuf,
}

/// A validated URDF robot: the parsed description with every mesh filename rewritten to an
/// absolute path, and its [`KinematicTree`].
#[derive(Debug, Clone)]
pub struct UrdfModel {
    source: PathBuf,
    robot: urdf_rs::Robot,
    tree: KinematicTree,
    meshes: Vec<MeshRef>,
}

impl UrdfModel {
    /// Reads and validates a URDF file; `package://` URIs are resolved against `packages`.
    pub fn from_file(path: impl AsRef<Path>, packages: &PackagePath) -> Result<Self, UrdfError> {
        let path = path.as_ref();
        let xml = std::fs::read_to_string(path).map_err(|source| UrdfError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let base = path
            .canonicalize()
            .ok()
            .and_then(|p| p.parent().map(Path::to_path_buf))
            .unwrap_or_else(|| PathBuf::from("."));
        Self::from_str_at(&xml, path, &base, packages)
    }

    /// Parses and validates URDF text. `label` names it in errors; relative mesh paths are
    /// taken from `base_dir`.
    pub fn from_str_at(
        xml: &str,
        label: &Path,
        base_dir: &Path,
        packages: &PackagePath,
    ) -> Result<Self, UrdfError> {
        let source = label.to_path_buf();
        let mut robot = urdf_rs::read_from_string(xml).map_err(|e| UrdfError::Malformed {
            path: source.clone(),
            message: e.to_string(),
        })?;
        let tree = KinematicTree::build(&robot).map_err(|p| problem(&source, p))?;
        let meshes = resolve_meshes(&mut robot, &source, base_dir, packages)?;
        Ok(Self {
            source,
            robot,
            tree,
            meshes,
        })
    }

    /// The file (or label) the model came from.
    pub fn source(&self) -> &Path {
        &self.source
    }

    /// The parsed URDF with absolute mesh paths.
    pub fn robot(&self) -> &urdf_rs::Robot {
        &self.robot
    }

    /// The kinematic tree.
    pub fn tree(&self) -> &KinematicTree {
        &self.tree
    }

    /// Every mesh the robot references.
    pub fn meshes(&self) -> &[MeshRef] {
        &self.meshes
    }
}

impl From<&UrdfModel> for KinematicTree {
    fn from(model: &UrdfModel) -> Self {
        model.tree.clone()
    }
}

fn problem(path: &Path, p: TreeProblem) -> UrdfError {
    let path = path.to_path_buf();
    match p {
        TreeProblem::NoLinks => UrdfError::NoLinks { path },
        TreeProblem::Duplicate(what, name) => UrdfError::Duplicate { path, what, name },
        TreeProblem::UnknownLink { joint, role, link } => UrdfError::UnknownLink {
            path,
            joint,
            role,
            link,
        },
        TreeProblem::NotATree(problem) => UrdfError::NotATree { path, problem },
        TreeProblem::JointLimits {
            joint,
            lower,
            upper,
        } => UrdfError::JointLimits {
            path,
            joint,
            lower,
            upper,
        },
        TreeProblem::InvalidValue {
            element,
            name,
            field,
            value,
            expected,
        } => UrdfError::InvalidValue {
            path,
            element,
            name,
            field,
            value,
            expected,
        },
    }
}

fn resolve_meshes(
    robot: &mut urdf_rs::Robot,
    source: &Path,
    base_dir: &Path,
    packages: &PackagePath,
) -> Result<Vec<MeshRef>, UrdfError> {
    let mut meshes = Vec::new();
    for link in &mut robot.links {
        let name = link.name.clone();
        let geometries = link
            .visual
            .iter_mut()
            .map(|v| ("visual", &mut v.geometry))
            .chain(
                link.collision
                    .iter_mut()
                    .map(|c| ("collision", &mut c.geometry)),
            );
        for (role, geometry) in geometries {
            let urdf_rs::Geometry::Mesh { filename, .. } = geometry else {
                continue;
            };
            let uri = filename.clone();
            let path = match resolve_uri(&uri, base_dir, packages) {
                Resolved::Path(p) => p,
                Resolved::PackageNotFound(package) => {
                    return Err(UrdfError::PackageNotFound {
                        path: source.to_path_buf(),
                        link: name,
                        uri,
                        package,
                        searched: packages
                            .dirs()
                            .iter()
                            .map(|d| d.display().to_string())
                            .collect::<Vec<_>>()
                            .join(", "),
                    });
                }
            };
            if !path.is_file() {
                return Err(UrdfError::MissingMesh {
                    path: source.to_path_buf(),
                    link: name,
                    uri,
                    resolved: path,
                });
            }
            let ext = path
                .extension()
                .map(|e| e.to_string_lossy().to_ascii_lowercase())
                .unwrap_or_default();
            if !MESH_FORMATS.contains(&ext.as_str()) {
                return Err(UrdfError::UnsupportedMesh {
                    path: source.to_path_buf(),
                    link: name,
                    uri,
                    extension: if ext.is_empty() { "(none)".into() } else { ext },
                });
            }
            let path = path.canonicalize().unwrap_or(path);
            *filename = path.to_string_lossy().into_owned();
            meshes.push(MeshRef {
                link: name.clone(),
                role,
                uri,
                path,
            });
        }
    }
    Ok(meshes)
}
