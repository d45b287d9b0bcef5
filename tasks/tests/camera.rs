//! The task cameras frame the workspace: the props at every corner of their placement
//! square are in the image, and picking's cube moves far enough in it to be read.

#![allow(clippy::unwrap_used)] // Tests unwrap: a failure is the assertion.

use dpl_tasks::{Placement, Split, Task, task};

/// Where the props' frame lands in a task's 64 × 64 image with the props at each corner
/// of the placement square.
fn corners_in_image(t: &dyn Task) -> Vec<[f64; 2]> {
    let h = t.side() / 2.0;
    let camera = t.camera(64);
    [(-h, -h), (-h, h), (h, -h), (h, h)]
        .into_iter()
        .map(|(dx, dy)| {
            let placement = Placement {
                dx,
                dy,
                yaw: 0.0,
                split: Split::Evaluation,
            };
            let scene = t.build(&placement, 1).unwrap();
            let p = scene.props.frame.translation.vector;
            camera.project([p.x, p.y, p.z]).unwrap()
        })
        .collect()
}

/// Every task's props stay inside its image wherever the placement puts them.
#[test]
fn every_task_camera_shows_the_props_at_every_corner_of_the_square() {
    for t in dpl_tasks::tasks() {
        for [u, v] in corners_in_image(t.as_ref()) {
            assert!(
                (4.0..=60.0).contains(&u) && (4.0..=60.0).contains(&v),
                "{}: a corner of the square lands at ({u:.1}, {v:.1}) of 64, at the image's edge",
                t.name()
            );
        }
    }
}

/// Regression: picking once shared a front camera 1.2 m from the cube, where its 8-cm
/// square spanned 5.0 × 3.4 px of 64 and the models trained on it closed the hand at one
/// point whatever the cube's position (docs/evaluation.md, "A picking camera that frames
/// the workspace"). Its own camera shows the square at least 8 × 6 px.
#[test]
fn the_picking_camera_shows_its_square_large_enough_to_read() {
    let px = corners_in_image(task("picking").unwrap().as_ref());
    let span = |k: usize| {
        let lo = px.iter().map(|p| p[k]).fold(f64::INFINITY, f64::min);
        let hi = px.iter().map(|p| p[k]).fold(f64::NEG_INFINITY, f64::max);
        hi - lo
    };
    let (width, height) = (span(0), span(1));
    assert!(
        width >= 8.0 && height >= 6.0,
        "the picking square spans {width:.1} × {height:.1} px of 64"
    );
}
