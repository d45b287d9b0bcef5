//! Triangle meshes of collider shapes, flat-shaded (one normal per face).

use bytemuck::{Pod, Zeroable};
use rapier3d::geometry::Shape;
use rapier3d::math::{Pose, Vector};

/// One vertex: position and face normal in the shape frame, and the index of the object it
/// belongs to within its draw batch.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct Vertex {
    /// Position (m).
    pub position: [f32; 3],
    /// Unit normal.
    pub normal: [f32; 3],
    /// Object index within the batch.
    pub object: u32,
}

/// Subdivisions of round shapes.
const ROUND: u32 = 12;

/// Triangles of a shape in its own frame, or `None` for shapes with no surface to draw
/// (half-spaces, heightfields, voxels are not drawn).
pub fn triangles(shape: &dyn Shape) -> Option<(Vec<Vector>, Vec<[u32; 3]>)> {
    if let Some(s) = shape.as_cuboid() {
        return Some(s.to_trimesh());
    }
    if let Some(s) = shape.as_ball() {
        return Some(s.to_trimesh(ROUND, ROUND / 2));
    }
    if let Some(s) = shape.as_cylinder() {
        return Some(s.to_trimesh(ROUND));
    }
    if let Some(s) = shape.as_capsule() {
        return Some(s.to_trimesh(ROUND, ROUND / 2));
    }
    if let Some(s) = shape.as_cone() {
        return Some(s.to_trimesh(ROUND));
    }
    if let Some(s) = shape.as_convex_polyhedron() {
        return Some(s.to_trimesh());
    }
    if let Some(s) = shape.as_trimesh() {
        return Some((s.vertices().to_vec(), s.indices().to_vec()));
    }
    if let Some(s) = shape.as_round_cuboid() {
        return Some(s.inner_shape.to_trimesh());
    }
    if let Some(s) = shape.as_round_cylinder() {
        return Some(s.inner_shape.to_trimesh(ROUND));
    }
    if let Some(c) = shape.as_compound() {
        let mut vertices = Vec::new();
        let mut indices = Vec::new();
        for (pose, part) in c.shapes() {
            let Some((v, i)) = triangles(part.as_ref()) else {
                continue;
            };
            let base = vertices.len() as u32;
            vertices.extend(v.into_iter().map(|p| transform(pose, p)));
            indices.extend(i.into_iter().map(|t| t.map(|k| k + base)));
        }
        return Some((vertices, indices));
    }
    None
}

fn transform(pose: &Pose, p: Vector) -> Vector {
    pose * p
}

/// Flat-shaded vertices (three per triangle) of indexed triangles posed by `pose`.
pub fn flat_vertices(vertices: &[Vector], indices: &[[u32; 3]], pose: &Pose) -> Vec<Vertex> {
    let mut out = Vec::with_capacity(indices.len() * 3);
    for tri in indices {
        let Some(p) = tri
            .iter()
            .map(|&k| vertices.get(k as usize).map(|v| transform(pose, *v)))
            .collect::<Option<Vec<_>>>()
        else {
            continue;
        };
        let n = (p[1] - p[0]).cross(p[2] - p[0]);
        if n.length() <= f32::EPSILON {
            continue;
        }
        let n = n.normalize();
        for v in p {
            out.push(Vertex {
                position: [v.x, v.y, v.z],
                normal: [n.x, n.y, n.z],
                object: 0,
            });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rapier3d::geometry::SharedShape;

    #[test]
    fn cube_has_outward_normals() {
        let shape = SharedShape::cuboid(0.5, 0.5, 0.5);
        let (v, i) = triangles(shape.as_ref()).unwrap();
        let verts = flat_vertices(&v, &i, &Pose::IDENTITY);
        assert_eq!(verts.len(), 36);
        for tri in verts.chunks(3) {
            let c = tri.iter().fold([0.0f32; 3], |a, v| {
                [
                    a[0] + v.position[0],
                    a[1] + v.position[1],
                    a[2] + v.position[2],
                ]
            });
            let dot: f32 = (0..3).map(|k| c[k] * tri[0].normal[k]).sum();
            assert!(dot > 0.0, "normal points out of the cube");
        }
    }
}
