use std::path::PathBuf;
use thiserror::Error;

/// Errors from reading, validating and loading a URDF.
#[derive(Debug, Error)]
pub enum UrdfError {
    /// The URDF file could not be read.
    #[error("cannot read URDF file {path}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file is not valid URDF XML.
    #[error("{path}: malformed URDF: {message}")]
    Malformed {
        /// The file (or a label for an in-memory string).
        path: PathBuf,
        /// The parser's message.
        message: String,
    },
    /// The robot has no links.
    #[error("{path}: the robot has no <link>")]
    NoLinks {
        /// The file.
        path: PathBuf,
    },
    /// A joint names a link that does not exist.
    #[error("{path}: joint `{joint}` refers to unknown {role} link `{link}`")]
    UnknownLink {
        /// The file.
        path: PathBuf,
        /// The joint.
        joint: String,
        /// `parent` or `child`.
        role: &'static str,
        /// The missing link.
        link: String,
    },
    /// Two elements share a name.
    #[error("{path}: duplicate {what} name `{name}`")]
    Duplicate {
        /// The file.
        path: PathBuf,
        /// `link` or `joint`.
        what: &'static str,
        /// The name.
        name: String,
    },
    /// The links do not form a tree with a single root.
    #[error("{path}: links do not form a single tree: {problem}")]
    NotATree {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        problem: String,
    },
    /// A joint's lower limit exceeds its upper limit.
    #[error("{path}: joint `{joint}` has lower limit {lower} > upper limit {upper}")]
    JointLimits {
        /// The file.
        path: PathBuf,
        /// The joint.
        joint: String,
        /// Lower limit.
        lower: f64,
        /// Upper limit.
        upper: f64,
    },
    /// A numeric field is negative, zero where it must be positive, or not finite.
    #[error("{path}: {element} `{name}` has invalid {field} = {value}: {expected}")]
    InvalidValue {
        /// The file.
        path: PathBuf,
        /// `link` or `joint`.
        element: &'static str,
        /// Element name.
        name: String,
        /// The field (mass, inertia ixx, effort, ...).
        field: &'static str,
        /// The value read.
        value: f64,
        /// What was expected.
        expected: &'static str,
    },
    /// A `package://` URI whose package is not on the search path.
    #[error(
        "{path}: link `{link}` mesh `{uri}`: package `{package}` not found on the package path \
         [{searched}] (pass --package-path DIR or set ROS_PACKAGE_PATH)"
    )]
    PackageNotFound {
        /// The URDF file.
        path: PathBuf,
        /// The link.
        link: String,
        /// The URI as written.
        uri: String,
        /// The package name.
        package: String,
        /// The directories searched, joined by ", ".
        searched: String,
    },
    /// A mesh file that does not exist.
    #[error("{path}: link `{link}` mesh `{uri}` not found (looked for {resolved})")]
    MissingMesh {
        /// The URDF file.
        path: PathBuf,
        /// The link.
        link: String,
        /// The filename as written.
        uri: String,
        /// The resolved path.
        resolved: PathBuf,
    },
    /// A mesh whose format is not supported.
    #[error(
        "{path}: link `{link}` mesh `{uri}` has unsupported format `{extension}` \
         (supported: stl, obj, dae)"
    )]
    UnsupportedMesh {
        /// The URDF file.
        path: PathBuf,
        /// The link.
        link: String,
        /// The filename as written.
        uri: String,
        /// The extension found.
        extension: String,
    },
    /// A mesh file that exists but could not be parsed.
    #[error("{path}: link `{link}` mesh {resolved} could not be loaded: {message}")]
    BadMesh {
        /// The URDF file.
        path: PathBuf,
        /// The link.
        link: String,
        /// The mesh file.
        resolved: PathBuf,
        /// Why.
        message: String,
    },
}

/// Errors of the kinematics (FK, Jacobian, IK) and of joint-space commands.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum KinematicsError {
    /// The frame is not a link of the robot.
    #[error("unknown frame `{frame}`; the robot's frames are: {available}")]
    UnknownFrame {
        /// The frame asked for.
        frame: String,
        /// The link names, joined by ", ".
        available: String,
    },
    /// Wrong number of joint values.
    #[error("expected {expected} joint values for the chain to `{frame}` ({joints}), got {got}")]
    DofMismatch {
        /// Movable joints of the chain.
        expected: usize,
        /// Values given.
        got: usize,
        /// The chain's tip.
        frame: String,
        /// The chain's movable joint names, joined by ", ".
        joints: String,
    },
    /// A joint value outside its limits.
    #[error("joint `{joint}` position {position} is outside its limits [{min}, {max}]")]
    OutOfLimit {
        /// The joint.
        joint: String,
        /// The value.
        position: f64,
        /// Lower limit.
        min: f64,
        /// Upper limit.
        max: f64,
    },
    /// A joint value that is not a finite number.
    #[error("joint `{joint}` position {position} is not finite")]
    NotFinite {
        /// The joint.
        joint: String,
        /// The value.
        position: f64,
    },
    /// A joint type that the kinematics does not handle lies on the chain.
    #[error(
        "joint `{joint}` of type {kind} on the chain to `{frame}` is not supported by the kinematics"
    )]
    UnsupportedJoint {
        /// The joint.
        joint: String,
        /// Its type.
        kind: String,
        /// The chain's tip.
        frame: String,
    },
    /// The chain has no movable joint.
    #[error("the chain to `{frame}` has no movable joint")]
    NoMovableJoint {
        /// The chain's tip.
        frame: String,
    },
    /// IK did not reach the tolerance.
    #[error(
        "IK did not converge to `{frame}`: best error {position_error:.5} m, \
         {rotation_error:.5} rad after {iterations} iterations and {restarts} restarts"
    )]
    IkFailed {
        /// The chain's tip.
        frame: String,
        /// Best position error.
        position_error: f64,
        /// Best rotation error.
        rotation_error: f64,
        /// Iterations of the best attempt.
        iterations: usize,
        /// Restarts tried.
        restarts: usize,
    },
}
