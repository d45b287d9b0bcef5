//! Turning URDF `<visual>` elements into render attachments of the link bodies.

use crate::{RobotHandle, UrdfError, UrdfModel, to_pose};
use dpl_sim::rapier3d::prelude::*;
use dpl_sim::{Attachment, Material, World};
use rapier3d_urdf::urdf_rs;

/// sRGB component (URDF colours are authored as displayed) to linear.
fn to_linear(c: f64) -> f32 {
    (c.clamp(0.0, 1.0) as f32).powf(2.2)
}

fn material_of(visual: &urdf_rs::Visual, robot: &urdf_rs::Robot, fallback: Material) -> Material {
    let color = visual.material.as_ref().and_then(|m| {
        m.color.as_ref().map(|c| c.rgba.0).or_else(|| {
            robot
                .materials
                .iter()
                .find(|g| g.name == m.name)
                .and_then(|g| g.color.as_ref().map(|c| c.rgba.0))
        })
    });
    match color {
        Some([r, g, b, _]) => Material::solid(to_linear(r), to_linear(g), to_linear(b)),
        None => fallback,
    }
}

/// The shapes of one URDF geometry, each with its pose in the geometry frame.
fn shapes_of(
    geometry: &urdf_rs::Geometry,
    model: &UrdfModel,
    link: &str,
) -> Result<Vec<(SharedShape, Pose)>, UrdfError> {
    Ok(match geometry {
        urdf_rs::Geometry::Box { size } => {
            let [x, y, z] = size.0.map(|v| v as Real / 2.0);
            if x <= 0.0 && y <= 0.0 && z <= 0.0 {
                Vec::new()
            } else {
                vec![(SharedShape::cuboid(x, y, z), Pose::IDENTITY)]
            }
        }
        urdf_rs::Geometry::Cylinder { radius, length } => vec![(
            SharedShape::cylinder(*length as Real / 2.0, *radius as Real),
            // Rapier cylinders are along y; URDF cylinders along z.
            Pose::rotation(Vector::X * std::f32::consts::FRAC_PI_2),
        )],
        urdf_rs::Geometry::Capsule { radius, length } => {
            vec![(
                SharedShape::capsule_z(*length as Real / 2.0, *radius as Real),
                Pose::IDENTITY,
            )]
        }
        urdf_rs::Geometry::Sphere { radius } => {
            vec![(SharedShape::ball(*radius as Real), Pose::IDENTITY)]
        }
        urdf_rs::Geometry::Mesh { filename, scale } => {
            let scale = scale
                .map(|s| Vector::new(s[0] as Real, s[1] as Real, s[2] as Real))
                .unwrap_or(Vector::splat(1.0));
            let bad = |message: String| UrdfError::BadMesh {
                path: model.source().to_path_buf(),
                link: link.to_string(),
                resolved: filename.into(),
                message,
            };
            let converter = MeshConverter::TriMeshWithFlags(TriMeshFlags::MERGE_DUPLICATE_VERTICES);
            let loaded = rapier3d_meshloader::load_from_path(filename, &converter, scale)
                .map_err(|e| bad(e.to_string()))?;
            let mut out = Vec::new();
            for shape in loaded {
                let shape = shape.map_err(|e| bad(e.to_string()))?;
                out.push((shape.shape, shape.pose));
            }
            out
        }
    })
}

/// Attaches every `<visual>` of the robot's links to their bodies, with the URDF colours,
/// and hides the collision shapes of links that have visuals (collision shapes are drawn
/// for links without any). Links without a body (empty frames merged away) draw nothing.
pub(crate) fn attach_visuals(
    model: &UrdfModel,
    robot: &RobotHandle,
    world: &mut World,
) -> Result<(), UrdfError> {
    let urdf = model.robot();
    let fallback = Material::solid(0.6, 0.6, 0.62);
    for (link, handle) in urdf.links.iter().zip(&robot.links) {
        let Some(body) = handle.body else { continue };
        let mut attached = 0;
        for visual in &link.visual {
            let material = material_of(visual, urdf, fallback);
            let origin = crate::tree::pose(&visual.origin);
            let origin = to_pose(&origin);
            for (shape, pose) in shapes_of(&visual.geometry, model, &link.name)? {
                world.visuals_mut().attach(Attachment {
                    body,
                    shape,
                    local_pose: origin * pose,
                    material,
                });
                attached += 1;
            }
        }
        if attached > 0 {
            for (collider, _) in &handle.colliders {
                world.visuals_mut().set_hidden(*collider, true);
            }
        } else if let Some(m) = link.visual.first().map(|v| material_of(v, urdf, fallback)) {
            for (collider, _) in &handle.colliders {
                world.visuals_mut().set_material(*collider, m);
            }
        }
    }
    Ok(())
}
