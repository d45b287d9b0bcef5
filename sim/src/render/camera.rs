//! Pinhole cameras: pose (eye, target, up), vertical field of view and image size.

use super::RenderError;
use rapier3d::glamx::glam::camera::rh::{proj::directx::perspective, view::look_at_mat4};
use rapier3d::glamx::{Mat4, Vec3, Vec4};

/// The largest image side the renderer accepts.
pub const MAX_SIZE: u32 = 1024;

/// A camera looking from `eye` at `target`, with `up` giving the image's upward direction.
///
/// ```
/// use dpl_sim::render::Camera;
/// let cam = Camera::new([1.0, 0.0, 1.0], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 45.0, 64, 64);
/// cam.validate().unwrap();
/// let centre = cam.project([0.0, 0.0, 0.0]).unwrap();
/// assert!((centre[0] - 32.0).abs() < 1e-3 && (centre[1] - 32.0).abs() < 1e-3);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// Eye position (m).
    pub eye: [f64; 3],
    /// Point looked at (m).
    pub target: [f64; 3],
    /// Up direction (need not be orthogonal to the view direction, must not be parallel).
    pub up: [f64; 3],
    /// Vertical field of view (degrees).
    pub fov_y_deg: f64,
    /// Image width (pixels).
    pub width: u32,
    /// Image height (pixels).
    pub height: u32,
    /// Near clipping distance (m).
    pub near: f64,
    /// Far clipping distance (m).
    pub far: f64,
}

fn v3(a: [f64; 3]) -> Vec3 {
    Vec3::new(a[0] as f32, a[1] as f32, a[2] as f32)
}

impl Camera {
    /// A camera with near 0.02 m and far 10 m.
    pub fn new(
        eye: [f64; 3],
        target: [f64; 3],
        up: [f64; 3],
        fov_y_deg: f64,
        width: u32,
        height: u32,
    ) -> Self {
        Self {
            eye,
            target,
            up,
            fov_y_deg,
            width,
            height,
            near: 0.02,
            far: 10.0,
        }
    }

    /// A `size` × `size` camera with world z up in the image, the scenes' usual framing.
    ///
    /// ```
    /// use dpl_sim::render::Camera;
    /// let cam = Camera::square_z_up([1.0, 0.0, 1.0], [0.0; 3], 45.0, 64);
    /// assert_eq!(cam, Camera::new([1.0, 0.0, 1.0], [0.0; 3], [0.0, 0.0, 1.0], 45.0, 64, 64));
    /// ```
    pub fn square_z_up(eye: [f64; 3], target: [f64; 3], fov_y_deg: f64, size: u32) -> Self {
        Self::new(eye, target, [0.0, 0.0, 1.0], fov_y_deg, size, size)
    }

    /// The same camera with another image size.
    pub fn with_size(mut self, width: u32, height: u32) -> Self {
        self.width = width;
        self.height = height;
        self
    }

    /// Checks size, field of view, clip planes and that the pose defines a view.
    pub fn validate(&self) -> Result<(), RenderError> {
        for (what, v) in [("width", self.width), ("height", self.height)] {
            if v == 0 || v > MAX_SIZE {
                return Err(RenderError::BadSize {
                    what,
                    value: v,
                    max: MAX_SIZE,
                });
            }
        }
        let finite = self
            .eye
            .iter()
            .chain(&self.target)
            .chain(&self.up)
            .chain([&self.fov_y_deg, &self.near, &self.far])
            .all(|v| v.is_finite());
        if !finite {
            return Err(RenderError::BadCamera(
                "a camera value is not finite".into(),
            ));
        }
        if !(self.fov_y_deg > 0.0 && self.fov_y_deg < 180.0) {
            return Err(RenderError::BadCamera(format!(
                "vertical field of view {} deg must be in (0, 180)",
                self.fov_y_deg
            )));
        }
        if !(self.near > 0.0 && self.far > self.near) {
            return Err(RenderError::BadCamera(format!(
                "clip planes near {} / far {} must satisfy 0 < near < far",
                self.near, self.far
            )));
        }
        let forward = v3(self.target) - v3(self.eye);
        if forward.length() < 1e-6 {
            return Err(RenderError::BadCamera("eye and target coincide".into()));
        }
        let up = v3(self.up);
        if up.length() < 1e-6 || forward.normalize().cross(up.normalize()).length() < 1e-4 {
            return Err(RenderError::BadCamera(format!(
                "the camera looks along its up vector {:?}: pick an up direction not parallel to target - eye",
                self.up
            )));
        }
        Ok(())
    }

    /// World-to-clip matrix (right-handed view, depth 0 … 1).
    pub fn view_proj(&self) -> Mat4 {
        let view = look_at_mat4(v3(self.eye), v3(self.target), v3(self.up));
        let aspect = self.width as f32 / self.height as f32;
        let proj = perspective(
            (self.fov_y_deg as f32).to_radians(),
            aspect,
            self.near as f32,
            self.far as f32,
        );
        proj * view
    }

    /// Pixel coordinates (x right, y down, pixel centres at +0.5) of a world point, or
    /// `None` behind the camera.
    pub fn project(&self, p: [f64; 3]) -> Option<[f64; 2]> {
        let clip = self.view_proj() * Vec4::new(p[0] as f32, p[1] as f32, p[2] as f32, 1.0);
        if clip.w <= 0.0 {
            return None;
        }
        let ndc_x = f64::from(clip.x / clip.w);
        let ndc_y = f64::from(clip.y / clip.w);
        Some([
            (ndc_x + 1.0) / 2.0 * f64::from(self.width),
            (1.0 - ndc_y) / 2.0 * f64::from(self.height),
        ])
    }
}
