//! Loading URDF files: the Panda, a third-party robot with `package://` STL/OBJ/DAE
//! meshes, and malformed inputs that must give clear errors.

#![allow(clippy::unwrap_used)] // Tests unwrap: a failure is the assertion.

use dpl_robots::{InsertOptions, PackagePath, SelfCollision, UrdfError, UrdfModel, panda};
use dpl_sim::WorldBuilder;
use std::path::{Path, PathBuf};

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures")
}

fn toy_arm() -> PathBuf {
    fixtures().join("ws/src/toy_arm_description/urdf/toy_arm.urdf")
}

#[test]
fn third_party_urdf_with_package_meshes_loads_and_simulates() {
    let packages = PackagePath::new(vec![fixtures().join("ws")]);
    let model = UrdfModel::from_file(toy_arm(), &packages).unwrap();
    assert_eq!(model.meshes().len(), 6, "3 visual + 3 collision meshes");
    for m in model.meshes() {
        assert!(m.path.is_absolute() && m.path.is_file(), "{m:?}");
    }
    let mut world = WorldBuilder::new().build().unwrap();
    let robot = model.insert(&mut world, &InsertOptions::default()).unwrap();
    for name in ["base_link", "link1", "link2"] {
        let link = robot.link(name).unwrap();
        assert_eq!(link.colliders.len(), 1, "{name} has its mesh collider");
        let (collider, _) = link.colliders[0];
        let shape = world.physics().colliders[collider].shape();
        assert!(
            shape.as_convex_polyhedron().is_some(),
            "{name}: mesh became a convex hull"
        );
        // The collider has the mesh's extent (boxes of 0.1, 0.3, 0.25 m height).
        let aabb = shape.compute_local_aabb();
        let height = aabb.maxs.z - aabb.mins.z;
        let expected = match name {
            "base_link" => 0.1,
            "link1" => 0.3,
            _ => 0.25,
        };
        assert!((height - expected).abs() < 1e-4, "{name}: height {height}");
    }
    assert_eq!(robot.joints.len(), 2);
    // The base is fixed: stepping leaves it in place while gravity folds the free arm.
    let base = robot.link("base_link").unwrap().body.unwrap();
    let before = world.physics().bodies[base].translation();
    robot.set_positions(world.physics_mut(), &[(1, 0.3)]);
    for _ in 0..200 {
        world.step();
    }
    assert_eq!(world.physics().bodies[base].translation(), before);
    let elbow = robot.joints[1].state(world.physics()).0;
    assert!(
        elbow > 0.3,
        "the unservoed elbow falls under gravity: {elbow}"
    );
    // URDF <dynamics> damping is applied to the joint (rapier3d-urdf ignores it).
    let (mb, id) = world
        .physics()
        .multibody_joints
        .get(robot.joints[0].handle)
        .unwrap();
    let dof = mb.link(id).unwrap().assembly_id();
    assert!((mb.damping()[dof] - 0.5).abs() < 1e-6);
}

#[test]
fn unknown_package_names_the_search_path() {
    let packages = PackagePath::new(vec![PathBuf::from("/nonexistent/ws")]);
    let err = UrdfModel::from_file(toy_arm(), &packages).unwrap_err();
    assert!(matches!(err, UrdfError::PackageNotFound { .. }), "{err}");
    let msg = err.to_string();
    for needle in [
        "toy_arm.urdf",
        "toy_arm_description",
        "/nonexistent/ws",
        "ROS_PACKAGE_PATH",
    ] {
        assert!(msg.contains(needle), "`{msg}` should mention `{needle}`");
    }
}

#[test]
fn panda_links_do_not_interpenetrate_at_reference_poses() {
    let model = panda::model().unwrap();
    let poses: [[f64; 7]; 4] = [
        panda::READY,
        [0.0, 0.0, 0.0, -0.0698, 0.0, 0.0, 0.0],
        [0.5, -0.3, 0.2, -2.0, 0.1, 1.8, -0.4],
        [-1.0, 0.6, -0.5, -1.2, 1.0, 2.5, 1.5],
    ];
    for q in poses {
        let mut world = WorldBuilder::new().build().unwrap();
        let options = InsertOptions {
            self_collision: SelfCollision::AdjacentOff,
            ..InsertOptions::default()
        };
        let robot = model.insert(&mut world, &options).unwrap();
        // Arm joints 0-6, fingers 7-8 opened (closed fingers touch each other, as they should).
        let mut values: Vec<(usize, f64)> = q.iter().copied().enumerate().collect();
        values.extend([(7, 0.02), (8, 0.02)]);
        robot.set_positions(world.physics_mut(), &values);
        world.step();
        let touching: Vec<String> = world
            .physics()
            .contact_pairs()
            .filter_map(|p| {
                p.find_deepest_contact()
                    .filter(|(_, c)| c.dist < 0.0)
                    .map(|_| p)
            })
            .map(|p| {
                let name = |c: dpl_sim::rapier3d::prelude::ColliderHandle| {
                    let body = world.physics().colliders[c].parent();
                    robot
                        .links
                        .iter()
                        .find(|l| l.body == body)
                        .map_or("?".to_string(), |l| l.name.clone())
                };
                let depth = p.find_deepest_contact().map_or(0.0, |(_, c)| c.dist);
                format!("{} / {} ({depth} m)", name(p.collider1), name(p.collider2))
            })
            .collect();
        assert!(touching.is_empty(), "q = {q:?}: self contacts {touching:?}");
    }
}

/// Writes `xml` to a temporary URDF (with an optional extra file) and loads it.
fn load_text(xml: &str, extra: Option<(&str, &[u8])>) -> Result<UrdfModel, UrdfError> {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("robot.urdf");
    std::fs::write(&path, xml).unwrap();
    if let Some((name, bytes)) = extra {
        std::fs::write(dir.path().join(name), bytes).unwrap();
    }
    let model = UrdfModel::from_file(&path, &PackagePath::default());
    // Insertion loads meshes: errors of unparseable meshes come from there.
    model.and_then(|m| {
        let mut world = WorldBuilder::new().build().unwrap();
        m.insert(&mut world, &InsertOptions::default()).map(|_| m)
    })
}

fn one_link(geometry: &str, mass: &str) -> String {
    format!(
        r#"<robot name="r">
  <link name="base"><inertial><mass value="{mass}"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <collision><geometry>{geometry}</geometry></collision></link>
  <link name="arm"><inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="j" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
</robot>"#
    )
}

fn expect_err(result: Result<UrdfModel, UrdfError>, needles: &[&str]) -> UrdfError {
    let err = result.expect_err("the input must be rejected");
    let msg = err.to_string();
    for n in needles {
        assert!(msg.contains(n), "`{msg}` should mention `{n}`");
    }
    err
}

#[test]
fn missing_file_is_reported_with_its_path() {
    let err = expect_err(
        UrdfModel::from_file("/no/such/robot.urdf", &PackagePath::default()),
        &["/no/such/robot.urdf", "cannot read"],
    );
    assert!(matches!(err, UrdfError::Io { .. }));
}

#[test]
fn malformed_xml_is_reported() {
    let err = expect_err(
        load_text("<robot name='r'><link name='a'>", None),
        &["robot.urdf", "malformed"],
    );
    assert!(matches!(err, UrdfError::Malformed { .. }));
    expect_err(load_text("not xml at all", None), &["malformed"]);
}

#[test]
fn missing_mesh_is_reported() {
    let err = expect_err(
        load_text(
            &one_link(r#"<mesh filename="meshes/gone.stl"/>"#, "1"),
            None,
        ),
        &["base", "meshes/gone.stl", "not found"],
    );
    assert!(matches!(err, UrdfError::MissingMesh { .. }));
}

#[test]
fn unsupported_mesh_format_is_reported() {
    let err = expect_err(
        load_text(
            &one_link(r#"<mesh filename="part.ply"/>"#, "1"),
            Some(("part.ply", b"ply\n")),
        ),
        &["part.ply", "unsupported format `ply`"],
    );
    assert!(matches!(err, UrdfError::UnsupportedMesh { .. }));
}

#[test]
fn corrupt_mesh_is_reported() {
    let err = expect_err(
        load_text(
            &one_link(r#"<mesh filename="bad.stl"/>"#, "1"),
            Some(("bad.stl", b"garbage")),
        ),
        &["bad.stl", "could not be loaded"],
    );
    assert!(matches!(err, UrdfError::BadMesh { .. }));
}

#[test]
fn inverted_joint_limits_are_reported() {
    let xml = one_link("<box size='0.1 0.1 0.1'/>", "1")
        .replace(r#"lower="-1" upper="1""#, r#"lower="1" upper="-1""#);
    let err = expect_err(
        load_text(&xml, None),
        &["joint `j`", "lower limit 1 > upper limit -1"],
    );
    assert!(matches!(err, UrdfError::JointLimits { .. }));
}

#[test]
fn negative_mass_is_reported() {
    let err = expect_err(
        load_text(&one_link("<box size='0.1 0.1 0.1'/>", "-2"), None),
        &["link `base`", "mass = -2"],
    );
    assert!(matches!(err, UrdfError::InvalidValue { .. }));
}

#[test]
fn structural_errors_are_reported() {
    let base = one_link("<box size='0.1 0.1 0.1'/>", "1");
    expect_err(
        load_text(
            &base.replace(r#"<child link="arm"/>"#, r#"<child link="nope"/>"#),
            None,
        ),
        &["unknown child link `nope`"],
    );
    expect_err(
        load_text(
            &base.replace(r#"<link name="arm">"#, r#"<link name="base">"#),
            None,
        ),
        &["duplicate link name `base`"],
    );
    let two_roots = base.replace("</robot>", r#"<link name="floating"/></robot>"#);
    expect_err(load_text(&two_roots, None), &["2 root links", "floating"]);
    expect_err(
        load_text(r#"<robot name="empty"></robot>"#, None),
        &["no <link>"],
    );
}
